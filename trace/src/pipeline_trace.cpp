// ommx-trace --pipeline: the scene's rays through a lowered ray tracing
// pipeline. Stages: raygen | miss | closest-hit | any-hit | intersection;
// groups: raygen, miss, triangles {closest-hit, any-hit}, procedural
// {closest-hit, intersection}; DeviceScene gives AABB instances hit record 1.
#include "ommx/trace/pipeline_trace.h"

#include <cstring>

#include "kTracePipelineAnyHitSpv.h"
#include "kTracePipelineClosestHitSpv.h"
#include "kTracePipelineIntersectionSpv.h"
#include "kTracePipelineMissSpv.h"
#include "kTracePipelineRaygenSpv.h"
#include "ommx/passes/lower_ray_tracing.h"
#include "ommx/trace/device_scene.h"
#include "ommx/vkutil/ray_tracing.h"

namespace ommx::vk {

namespace {
struct GpuRay {
  float originTMin[4], directionTMax[4];
  uint32_t cullMask, flags, confirm, pad;
};
struct GpuCandidate {
  uint32_t type, instance, geometry, primitive;
  float t;
  uint32_t pad[3];
};
struct GpuResult {
  uint32_t candidateCount, type, instance, geometry, primitive;
  float t, u, v;
};

VkRayTracingShaderGroupCreateInfoKHR group(VkRayTracingShaderGroupTypeKHR type, uint32_t general,
                                           uint32_t closest, uint32_t any, uint32_t isec) {
  VkRayTracingShaderGroupCreateInfoKHR g{
      VK_STRUCTURE_TYPE_RAY_TRACING_SHADER_GROUP_CREATE_INFO_KHR};
  g.type = type;
  g.generalShader = general;
  g.closestHitShader = closest;
  g.anyHitShader = any;
  g.intersectionShader = isec;
  return g;
}
}  // namespace

Result<std::vector<RayTrace>> tracePipelineOnDevice(Context& ctx, const Scene& scene,
                                                    uint32_t maxCandidates) {
  if (!ctx.hasRayTracingPipeline())
    return Status::error("--pipeline: the device has no VK_KHR_ray_tracing_pipeline");
  RayTracingPipelineInput in;
  const bool micromaps = !scene.khr || scene.enableOpacityMicromap;
  in.flags = micromaps ? kPipelineCreateRayTracingOpacityMicromap : 0;
  in.stages = {{VK_SHADER_STAGE_RAYGEN_BIT_KHR, kTracePipelineRaygenSpv},
               {VK_SHADER_STAGE_MISS_BIT_KHR, kTracePipelineMissSpv},
               {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, kTracePipelineClosestHitSpv},
               {VK_SHADER_STAGE_ANY_HIT_BIT_KHR, kTracePipelineAnyHitSpv},
               {VK_SHADER_STAGE_INTERSECTION_BIT_KHR, kTracePipelineIntersectionSpv}};
  const uint32_t u = VK_SHADER_UNUSED_KHR;
  in.groups = {group(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, u, u, u),
               group(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, u, u, u),
               group(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, u, 2, 3, u),
               group(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, u, 2, u, 4)};
  const RayTracingLowering lowering;
  auto lowered = lowering.lowerPipeline(in);
  if (!lowered) return lowered.status();

  RayTracingPipelineDesc desc;
  for (const auto& s : lowered->stages) desc.stages.push_back({s.stage, s.spirv});
  desc.groups = lowered->groups;
  desc.raygenGroup = 0;
  desc.missGroups = {1};
  desc.hitGroups = {2, 3};
  desc.bindings = {{0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR},
                   {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 3, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 4, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 5, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {lowered->tableSet, lowered->tableBinding, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER}};
  desc.pushConstantSize = 8;
  desc.flags = VkPipelineCreateFlags(lowered->flags);
  auto pipeline = RayTracingPipeline::create(ctx, desc);
  if (!pipeline) return pipeline.status();

  auto built = DeviceScene::build(ctx, scene);
  if (!built) return built.status();
  const uint32_t n = uint32_t(scene.rays.size());
  std::vector<GpuRay> rays(n);
  for (uint32_t i = 0; i < n; ++i) {
    const SceneRay& r = scene.rays[i];
    rays[i] = {{r.origin[0], r.origin[1], r.origin[2], r.tMin},
               {r.direction[0], r.direction[1], r.direction[2], r.tMax},
               r.cullMask,
               r.flags,
               r.confirm ? 1u : 0u,
               0};
  }
  // createBuffer zeroes: every result's candidate count starts at 0.
  auto rayBuf = ctx.createBuffer(rays.data(), rays.size() * sizeof(GpuRay),
                                 VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto resBuf = ctx.createBuffer(size_t(n) * sizeof(GpuResult), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto candBuf = ctx.createBuffer(size_t(n) * maxCandidates * sizeof(GpuCandidate),
                                  VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !resBuf || !candBuf) return Status::error("buffer allocation failed");
  const std::vector<DescriptorBinding> bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, built->tlas()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, resBuf->handle()},
      {0, 3, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, candBuf->handle()},
      {0, 4, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->aabbIndex().handle()},
      {0, 5, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->aabbs().handle()},
      {lowered->tableSet, lowered->tableBinding, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
       built->tableBuffer().buffer()}};
  const uint32_t pc[2] = {n, maxCandidates};
  if (n)
    if (Status s = pipeline->trace(bindings,
                                   std::span(reinterpret_cast<const uint8_t*>(pc), sizeof(pc)), n);
        !s)
      return s;

  std::vector<RayTrace> out(n);
  const GpuResult* res = resBuf->as<GpuResult>();
  const GpuCandidate* cand = candBuf->as<GpuCandidate>();
  for (uint32_t i = 0; i < n; ++i) {
    if (res[i].candidateCount > maxCandidates)
      return Status::error(
          "rays[" + std::to_string(i) + "]: " + std::to_string(res[i].candidateCount) +
          " candidates exceed the recording limit of " + std::to_string(maxCandidates));
    for (uint32_t c = 0; c < res[i].candidateCount; ++c) {
      const GpuCandidate& g = cand[size_t(i) * maxCandidates + c];
      out[i].candidates.push_back({g.type, g.instance, g.geometry, g.primitive, g.t});
    }
    out[i].committed = {res[i].type, res[i].instance, res[i].geometry, res[i].primitive,
                        res[i].t,    res[i].u,        res[i].v};
  }
  return out;
}

}  // namespace ommx::vk
