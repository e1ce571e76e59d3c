// Layer mode for ray tracing pipelines, before the layer lowers them: the
// pipeline case shape of tests/omm_pipeline_harness.h (raygen tracing one ray
// per point, any-hit recording, closest-hit / miss recording the outcome and
// the custom index, an intersection shader for AABBs) lowered by
// RayTracingLowering::lowerPipeline with a RegistryBackend, over a registry,
// BLASes and TLAS prepared as the layer prepares them
// (tests/registry_harness.h). Every ray's record is compared with the C++
// rules (core/opacity_rules.h) applied to the registry's records.
#pragma once

#include <string>
#include <vector>

#include "ommx/passes/lower_ray_tracing.h"
#include "registry_harness.h"

struct RegPipelineRun {
  std::vector<uint32_t> rayFlags;  // every point is traced with each
  bool applicationAnyHit = true;   // else triangle groups get the supplied any-hit
  uint32_t anyHitPolicy = 0;       // 0 accept, 1 ignoreIntersectionEXT, 2 terminateRayEXT
  bool micromapsEnabled = true;    // VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT
  // The hit groups in a library lowered on its own (layer mode too), linked
  // by the pipeline holding raygen and miss.
  bool asLibraries = false;
};

struct RegPipelineReport {
  uint64_t rays = 0, mismatches = 0;
  uint64_t perOutcome[4] = {0, 0, 0, 0};  // expected CandidateOutcome counts
  uint64_t appCustomIndices = 0;          // hits whose custom index came from a record
  uint64_t anyHitCalls = 0, intersectionCalls = 0;
  // CullNoOpaque rays on non-opaque AABBs without a geometry record, which
  // the intersection prologue cannot cull (expected as such).
  uint64_t undescribedAabbRays = 0;
  uint32_t suppliedAnyHits = 0;
  std::vector<std::string> firstMismatches;
  std::string error;
};

RegPipelineReport runRegistryPipeline(ommx::vk::Context& ctx,
                                      const ommx::RayTracingLowering& lowering,
                                      const RegScene& scene, const RegPipelineRun& run);
