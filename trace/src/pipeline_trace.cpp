// ommx-trace --pipeline: the scene's rays through a lowered ray tracing
// pipeline. Stages: raygen | miss | closest-hit | any-hit | intersection;
// groups: raygen, miss, triangles {closest-hit, any-hit}, procedural
// {closest-hit, intersection}; DeviceScene gives AABB instances hit record 1.
#include "ommx/trace/pipeline_trace.h"

#include <cstring>

#include "ommx/passes/lower_ray_tracing.h"
#include "ommx/trace/device_scene.h"
#include "ommx/trace/trace_io.h"
#include "ommx/vkutil/ray_tracing.h"

namespace ommx::vk {

Result<std::vector<RayTrace>> tracePipelineOnDevice(Context& ctx, const Scene& scene,
                                                    uint32_t maxCandidates) {
  if (!ctx.hasRayTracingPipeline())
    return Status::error("--pipeline: the device has no VK_KHR_ray_tracing_pipeline");
  RayTracingPipelineInput in;
  in.flags = trace_io::pipelineUsesMicromaps(scene) ? kPipelineCreateRayTracingOpacityMicromap : 0;
  for (const trace_io::PipelineStage& s : trace_io::pipelineStages())
    in.stages.push_back({s.stage, s.spirv});
  in.groups = trace_io::pipelineGroups();
  const RayTracingLowering lowering;
  auto lowered = lowering.lowerPipeline(in);
  if (!lowered) return lowered.status();
  // Table mode: the lowering chose where the table goes.
  const TableBinding table = std::get<TableBinding>(lowered->backend);

  RayTracingPipelineDesc desc;
  for (const auto& s : lowered->stages) desc.stages.push_back({s.stage, s.spirv});
  desc.groups = lowered->groups;
  desc.raygenGroup = trace_io::kPipelineRaygenGroup;
  desc.missGroups = {trace_io::kPipelineMissGroup};
  desc.hitGroups = {trace_io::kPipelineHitGroups[0], trace_io::kPipelineHitGroups[1]};
  desc.bindings = {{0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR},
                   {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 3, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 4, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 5, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {table.set, table.binding, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER}};
  desc.pushConstantSize = 8;
  desc.flags = VkPipelineCreateFlags(lowered->flags);
  auto pipeline = RayTracingPipeline::create(ctx, desc);
  if (!pipeline) return pipeline.status();

  auto built = DeviceScene::build(ctx, scene);
  if (!built) return built.status();
  const uint32_t n = uint32_t(scene.rays.size());
  const std::vector<trace_io::GpuRay> rays = trace_io::gpuRays(scene);
  // createBuffer zeroes: every result's candidate count starts at 0.
  auto rayBuf = ctx.createBuffer(rays.data(), rays.size() * sizeof(trace_io::GpuRay),
                                 VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto resBuf =
      ctx.createBuffer(size_t(n) * sizeof(trace_io::GpuResult), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto candBuf = ctx.createBuffer(size_t(n) * maxCandidates * sizeof(trace_io::GpuCandidate),
                                  VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !resBuf || !candBuf) return Status::error("buffer allocation failed");
  const std::vector<DescriptorBinding> bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, built->tlas()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, resBuf->handle()},
      {0, 3, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, candBuf->handle()},
      {0, 4, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->aabbIndex().handle()},
      {0, 5, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->aabbs().handle()},
      {table.set, table.binding, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->tableBuffer().buffer()}};
  const uint32_t pc[2] = {n, maxCandidates};
  if (n)
    if (Status s = pipeline->trace(bindings,
                                   std::span(reinterpret_cast<const uint8_t*>(pc), sizeof(pc)), n);
        !s)
      return s;

  return trace_io::readTraces(resBuf->as<trace_io::GpuResult>(),
                              candBuf->as<trace_io::GpuCandidate>(), n, maxCandidates);
}

}  // namespace ommx::vk
