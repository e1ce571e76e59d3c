// The CPU reference of traversal: for one ray through a Scene, every
// candidate a conforming implementation meets, what it must do with each
// (docs/semantics.md section 4, plus culling masks, facing and skip flags), and
// which hits it may commit. The oracle of the tests and of ommx-trace --check.
#pragma once

#include <string>
#include <vector>

#include "ommx/core/opacity_rules.h"
#include "ommx/core/scene.h"

namespace ommx {

struct ReferenceCandidate {
  uint32_t type = 1;  // 1 triangle, 2 AABB
  uint32_t instance = 0, geometry = 0, primitive = 0;
  double t = 0;         // triangles: the hit; AABBs: the entry distance, clamped to tMin
  double u = 0, v = 0;  // triangles: barycentrics
  CandidateOutcome outcome = CandidateOutcome::kNonOpaque;
  // Near an edge of the triangle or of a micro-triangle, or at tMin/tMax,
  // where float traversal may decide either way: not checked.
  bool ambiguous = false;
};

struct ReferenceRay {
  std::vector<ReferenceCandidate> candidates;  // all geometric hits in [tMin, tMax], sorted by t
  // The hit committed when every candidate is processed in t order (the
  // closest acceptable one), as a RayTrace.
  RayTrace trace;
};

ReferenceRay traceReference(const Scene& scene, const SceneRay& ray);

// Compares what a device did for ray `index` with the reference; empty when
// it conforms, else a description naming the ray, the scene elements and both
// answers. Order-independent: the committed hit (the closest, or any
// acceptable one under TerminateOnFirstHit), every candidate that must be
// returned (closer than the committed hit) and none that must not be.
std::string checkRay(const Scene& scene, uint32_t index, const RayTrace& device);

}  // namespace ommx
