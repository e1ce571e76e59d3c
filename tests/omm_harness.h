// Runs the conformance case shape (docs/semantics.md section 6) through the whole
// emulation — micromaps, EmulatedBlas, SceneTables, lowered shader on
// lavapipe — and compares every ray with the C++ rules.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "ommx/core/opacity_rules.h"
#include "ommx/runtime/scene_tables.h"
#include "ommx/vkutil/compute.h"
#include "ommx/vkutil/context.h"

struct OmmTarget {
  // One triangle (0,0,0) (1,0,0) (0,1,0); primitiveCount is 1.
  ommx::GeometryDesc geometry;
  uint32_t instanceFlags = 0;
  VkBuildAccelerationStructureFlagsKHR buildFlags = 0;
  // Where rays hit it, in barycentrics (u weights vertex 1, v vertex 2).
  std::vector<std::array<float, 2>> points;
};

struct OmmRun {
  std::vector<uint32_t> rayFlags;  // every point of every target is traced with each
  bool micromapsEnabled = true;    // what the shader's semantics say (KHR mode false: off)
  std::vector<ommx::vk::SpecializationValue> specialization;
  uint32_t timedDispatches = 0;  // > 0: OmmReport::dispatchMs is the fastest of so many
};

struct OmmReport {
  uint64_t rays = 0;
  uint64_t mismatches = 0;
  uint64_t perOutcome[3] = {0, 0, 0};  // expected 0/1/2 counts: the cases really vary
  std::vector<std::string> firstMismatches;
  std::string error;  // set when the run itself failed
  double dispatchMs = 0;
};

// The centroids of every micro-triangle at `level` (or `limit` of them,
// spread over the index range).
std::vector<std::array<float, 2>> microTriangleCentroids(uint32_t level, uint32_t limit = ~0u);

// What a conforming implementation gives the candidate of target `t` at
// point `p` for `rayFlags`; `enabled`: micromaps enabled (the shader's
// semantics).
ommx::CandidateOutcome expectedOutcome(const OmmTarget& t, std::array<float, 2> p,
                                       uint32_t rayFlags, bool enabled);

// `lowered` must be tests/shaders/omm_shape.comp after the lowering pass, with
// its table buffer at set 1 binding 0.
// `raw`, when given, receives every ray's result word.
OmmReport runOmmShape(ommx::vk::Context& ctx, std::span<const uint32_t> lowered,
                      const std::vector<OmmTarget>& targets, const OmmRun& run,
                      std::vector<uint32_t>* raw = nullptr);
