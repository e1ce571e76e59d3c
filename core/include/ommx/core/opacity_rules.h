// The opacity rules of traversal (docs/semantics.md section 4) as pure functions:
// what happens to one candidate given where its opacity comes from, the
// instance's flags and the ray's flags. The GLSL module implements the same
// functions (glsl/ommx/micromap.glsl) and a GPU test proves them equal.
#pragma once

#include <cstdint>

#include "ommx/core/micromap_state.h"

namespace ommx {

enum class CandidateOutcome : uint8_t {
  kIgnored = OMMX_OUTCOME_IGNORED,  // a transparent micro-triangle: dropped, nothing can revive it
  kCulled = OMMX_OUTCOME_CULLED,    // dropped by CullOpaque / CullNoOpaque
  kOpaque = OMMX_OUTCOME_OPAQUE,    // committed by traversal itself
  kNonOpaque =
      OMMX_OUTCOME_NON_OPAQUE,  // returned from rayQueryProceedEXT for the shader to confirm
};

const char* toString(CandidateOutcome outcome);

// Where a triangle candidate's opacity comes from.
struct TriangleOpacity {
  // A micromap (or special index) is attached to the candidate's geometry.
  bool micromapAttached = false;
  // The micro-triangle's state (or the special index's); used when attached.
  MicromapState state = MicromapState::kTransparent;
  // The geometry's VK_GEOMETRY_OPAQUE_BIT_KHR; used when no micromap applies.
  bool geometryOpaque = false;
};

CandidateOutcome classifyTriangleCandidate(const TriangleOpacity& opacity, uint32_t instanceFlags,
                                           uint32_t rayFlags);

// AABB candidates ignore micromaps but obey the opacity overrides and culls.
CandidateOutcome classifyAabbCandidate(bool geometryOpaque, uint32_t instanceFlags,
                                       uint32_t rayFlags);

// The mutually exclusive ray flags of docs/semantics.md 4.5: at most one of
// Opaque, NoOpaque, CullOpaque, CullNoOpaque.
bool rayOpacityFlagsAreExclusive(uint32_t rayFlags);

}  // namespace ommx
