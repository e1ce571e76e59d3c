// The conformance case shape for ray tracing pipelines (docs/ray-tracing.md,
// "Tests"): a ray generation shader traces one ray per point of each target
// (the micro-triangle centroids), an any-hit shader records that it ran and
// accepts, ignores or terminates, closest-hit and miss record the outcome,
// an intersection shader reports AABB hits. The application's pipeline goes
// through ommx::RayTracingLowering::lowerPipeline onto lavapipe; every ray's
// record is compared with what the C++ rules (core/opacity_rules.h) say a
// native implementation does.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "omm_harness.h"
#include "ommx/passes/lower_ray_tracing.h"

struct OmmPipelineRun {
  std::vector<uint32_t> rayFlags;  // every point of every target is traced with each
  bool applicationAnyHit = true;   // hit groups have the application's any-hit
  uint32_t anyHitPolicy = 1;       // 0 accept, 1 ignoreIntersectionEXT, 2 terminateRayEXT
  bool micromapsEnabled = true;    // VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT
  // A ray generation shader whose flags are a constant (then rayFlags must be
  // that one value); empty: the one reading each ray's flags.
  std::span<const uint32_t> raygen;
  // Recursion: closest-hit traces the same ray again with these flags (and
  // reports what the second ray met); needs applicationAnyHit false.
  std::optional<uint32_t> secondRayFlags;
  // The application's any-hit module; empty: the one with a vec2 hit
  // attribute (tests/shaders/rt/omm_pipeline.rahit).
  std::span<const uint32_t> anyHit;
  // The procedural hit group's own any-hit module (empty: the procedural
  // group shares `anyHit` with the triangle group) and the intersection
  // module (empty: tests/shaders/rt/omm_pipeline.rint, reporting the
  // attributes (0.25, 0.5)). With `checkAabbAttributes` false closest-hit's
  // reading of an AABB hit's attributes as a vec2 is not compared (an
  // intersection shader reporting another type).
  std::span<const uint32_t> proceduralAnyHit;
  std::span<const uint32_t> intersection;
  bool checkAabbAttributes = true;
  // Take the hit groups from a pipeline library lowered on its own.
  bool asLibraries = false;
  // EmulatedBlasOptions::partitionOpaqueTriangles: fully opaque triangles go
  // to an opaque driver geometry (then the tables say so in their header).
  bool partition = false;
};

struct OmmPipelineReport {
  uint64_t rays = 0;
  uint64_t mismatches = 0;
  uint64_t perOutcome[4] = {0, 0, 0, 0};            // expected CandidateOutcome counts
  uint64_t anyHitCalls = 0, intersectionCalls = 0;  // observed
  uint32_t suppliedAnyHits = 0;
  std::vector<std::string> firstMismatches;
  std::string error;  // set when the run itself failed
};

// Targets whose geometry type is kAabbs get a box over the unit triangle's
// bounds and the procedural hit group; the others the unit triangle.
OmmPipelineReport runOmmPipeline(ommx::vk::Context& ctx, const ommx::RayTracingLowering& lowering,
                                 const std::vector<OmmTarget>& targets, const OmmPipelineRun& run);
