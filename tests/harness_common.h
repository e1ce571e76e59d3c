// What the scene harnesses (omm_harness, omm_pipeline_harness,
// registry_harness, registry_pipeline_harness) do alike: the ray-per-
// invocation compute dispatch, the SceneTables and TLAS of the table-mode
// scenes, and the per-ray records the pipeline harnesses trace into.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "ommx/passes/lower_ray_tracing.h"
#include "ommx/runtime/scene_tables.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/compute.h"
#include "ommx/vkutil/ray_tracing.h"
#include "timed_dispatch.h"

namespace ommx::test {

// One invocation per ray of `d`, whose push constant is the ray count: groups
// of 64 in rows of at most 4096 groups (maxComputeWorkGroupCount[0] may be
// 65535); timed as timedDispatch.
inline Status dispatchPerRay(vk::Context& ctx, vk::ComputeDispatch& d, uint32_t rays,
                             uint32_t repetitions, double* fastestMs) {
  d.pushConstants.resize(4);
  std::memcpy(d.pushConstants.data(), &rays, 4);
  const uint32_t groups = (rays + 63) / 64;
  d.groupCountX = std::min(groups, 4096u);
  d.groupCountY = (groups + 4095) / 4096;
  return timedDispatch(ctx, d, repetitions, fastestMs);
}

// A table-mode scene: the tables over `instances` of `blases`, and the TLAS
// of the driver's instances they give.
struct TableScene {
  SceneTables tables;
  vk::AccelerationStructure tlas;
};

inline Result<TableScene> buildTableScene(
    vk::Context& ctx, std::span<const VkAccelerationStructureInstanceKHR> instances,
    const std::vector<EmulatedBlas>& blases) {
  std::vector<const EmulatedBlas*> blasOf;
  for (const auto& b : blases) blasOf.push_back(&b);
  auto tables = SceneTables::build(instances, blasOf);
  if (!tables) return tables.status();
  auto tlas = vk::buildTopLevel(ctx, tables->driverInstances());
  if (!tlas) return tlas.status();
  return TableScene{std::move(*tables), std::move(*tlas)};
}

// Target or instance k of a scene: its BLAS at z = 4k (where the rays of k
// start, at 4k + 1), mask 0xFF.
inline VkAccelerationStructureInstanceKHR sceneInstance(size_t k, uint32_t flags,
                                                        VkDeviceAddress blas) {
  VkAccelerationStructureInstanceKHR inst{};
  inst.transform = vk::identityTransform();
  inst.transform.matrix[2][3] = 4.0f * float(k);
  inst.mask = 0xFF;
  inst.flags = flags;
  inst.accelerationStructureReference = blas;
  return inst;
}

// A pipeline library lowered on its own, as vkCreateRayTracingPipelinesKHR's
// pLibraryInfo gets it.
inline vk::RayTracingLibraryDesc libraryDesc(const RayTracingPipelineOutput& library) {
  vk::RayTracingLibraryDesc lib;
  for (const auto& s : library.stages) lib.stages.push_back({s.stage, s.spirv});
  lib.groups = library.groups;
  lib.flags = VkPipelineCreateFlags(library.flags);
  return lib;
}

// The pipeline harnesses' per-ray record (OMM_RECORD_WORDS words,
// tests/shaders/rt/omm_pipeline.glsl); what a stage did not write stays
// kRecordSentinel.
constexpr uint32_t kRecordWords = 13;
constexpr uint32_t kRecordSentinel = 0xEEEEEEEEu;

// Clears the records of `rays` rays at `records`, then traces them with push
// constants {ray count, any-hit policy, second ray flags}: the counters of
// any-hit and intersection calls (words 1 and 4) start at 0, the rest at
// the sentinel.
inline Status traceRecords(vk::RayTracingPipeline& pipeline,
                           std::span<const vk::DescriptorBinding> bindings, uint32_t* records,
                           uint32_t rays, uint32_t anyHitPolicy, uint32_t secondRayFlags) {
  for (size_t i = 0; i < rays; ++i) {
    uint32_t* r = records + i * kRecordWords;
    std::fill(r, r + kRecordWords, kRecordSentinel);
    r[1] = r[4] = 0;  // counters
  }
  const uint32_t push[3] = {rays, anyHitPolicy, secondRayFlags};
  return pipeline.trace(bindings, std::span(reinterpret_cast<const uint8_t*>(push), sizeof(push)),
                        rays);
}

}  // namespace ommx::test
