#include "ommx/core/opacity_rules.h"

#include <bit>

namespace ommx {
namespace {

// Steps 4 and 5 of docs/semantics.md section 4, shared by triangles and AABBs:
// overrides (instance first, then ray, so a ray flag wins), then culling.
CandidateOutcome overrideAndCull(bool opaque, uint32_t instanceFlags, uint32_t rayFlags) {
  if (instanceFlags & kInstanceForceOpaque) opaque = true;
  if (instanceFlags & kInstanceForceNoOpaque) opaque = false;
  if (rayFlags & kRayOpaque) opaque = true;
  if (rayFlags & kRayNoOpaque) opaque = false;
  if (opaque && (rayFlags & kRayCullOpaque)) return CandidateOutcome::kCulled;
  if (!opaque && (rayFlags & kRayCullNoOpaque)) return CandidateOutcome::kCulled;
  return opaque ? CandidateOutcome::kOpaque : CandidateOutcome::kNonOpaque;
}

}  // namespace

const char* toString(CandidateOutcome outcome) {
  switch (outcome) {
    case CandidateOutcome::kIgnored:
      return "ignored";
    case CandidateOutcome::kCulled:
      return "culled";
    case CandidateOutcome::kOpaque:
      return "opaque";
    case CandidateOutcome::kNonOpaque:
      return "non-opaque";
  }
  return "?";
}

CandidateOutcome classifyTriangleCandidate(const TriangleOpacity& opacity, uint32_t instanceFlags,
                                           uint32_t rayFlags) {
  // Step 1: no micromap, or the instance switched micromaps off.
  if (!opacity.micromapAttached || (instanceFlags & kInstanceDisableOpacityMicromaps))
    return overrideAndCull(opacity.geometryOpaque, instanceFlags, rayFlags);

  // Steps 2 and 3: the micro-triangle's state, with the 2-state override.
  const bool force2State = (instanceFlags & kInstanceForceOpacityMicromap2State) ||
                           (rayFlags & kRayForceOpacityMicromap2State);
  bool opaque = false;
  switch (opacity.state) {
    case MicromapState::kTransparent:
      return CandidateOutcome::kIgnored;
    case MicromapState::kOpaque:
      opaque = true;
      break;
    case MicromapState::kUnknownTransparent:
      if (force2State) return CandidateOutcome::kIgnored;
      opaque = false;
      break;
    case MicromapState::kUnknownOpaque:
      opaque = force2State;
      break;
  }
  return overrideAndCull(opaque, instanceFlags, rayFlags);
}

CandidateOutcome classifyAabbCandidate(bool geometryOpaque, uint32_t instanceFlags,
                                       uint32_t rayFlags) {
  return overrideAndCull(geometryOpaque, instanceFlags, rayFlags);
}

bool rayOpacityFlagsAreExclusive(uint32_t rayFlags) {
  return std::popcount(rayFlags &
                       (kRayOpaque | kRayNoOpaque | kRayCullOpaque | kRayCullNoOpaque)) <= 1;
}

}  // namespace ommx
