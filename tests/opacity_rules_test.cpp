// Table-driven tests of docs/semantics.md section 4. The expectations are written
// out as the section's tables, not computed by the code under test.
#include "ommx/core/opacity_rules.h"

#include <gtest/gtest.h>

using namespace ommx;
using O = CandidateOutcome;
using S = MicromapState;

namespace {

// Section 4.3's table: the class of a micro-triangle before the overrides.
enum class Base { kIgnored, kOpaque, kNonOpaque };
Base stateTable(S s, bool override2State) {
  static const Base table[4][2] = {
      /* transparent (0)         */ {Base::kIgnored, Base::kIgnored},
      /* opaque (1)              */ {Base::kOpaque, Base::kOpaque},
      /* unknown-transparent (2) */ {Base::kNonOpaque, Base::kIgnored},
      /* unknown-opaque (3)      */ {Base::kNonOpaque, Base::kOpaque},
  };
  return table[int(s)][override2State];
}

// Sections 4.4 and 4.5: the opacity-affecting ray flag of a ray (at most one).
const uint32_t kRayOpacityFlags[] = {0, kRayOpaque, kRayNoOpaque, kRayCullOpaque, kRayCullNoOpaque};
// The instance overrides: none, FORCE_OPAQUE, FORCE_NO_OPAQUE, both (the later one, NO_OPAQUE,
// wins).
const uint32_t kInstanceOverrides[] = {0, kInstanceForceOpaque, kInstanceForceNoOpaque,
                                       kInstanceForceOpaque | kInstanceForceNoOpaque};

O expectedAfterOverrides(bool opaque, uint32_t instanceOverride, uint32_t rayFlag) {
  // Later wins: FORCE_OPAQUE, FORCE_NO_OPAQUE, ray Opaque, ray NoOpaque.
  if (instanceOverride == kInstanceForceOpaque) opaque = true;
  if (instanceOverride & kInstanceForceNoOpaque) opaque = false;
  switch (rayFlag) {
    case kRayOpaque:
      return O::kOpaque;
    case kRayNoOpaque:
      return O::kNonOpaque;
    case kRayCullOpaque:
      return opaque ? O::kCulled : O::kNonOpaque;
    case kRayCullNoOpaque:
      return opaque ? O::kOpaque : O::kCulled;
    default:
      return opaque ? O::kOpaque : O::kNonOpaque;
  }
}

}  // namespace

// Every combination: attached or not, 4 states, geometry opaque or not, the
// instance's FORCE_OPAQUE/FORCE_NO_OPAQUE/FORCE_2_STATE/DISABLE flags and
// facing flags, every legal opacity ray flag, with and without 0x400 and the
// flags that must not matter (TerminateOnFirstHit, facing culls, skips).
TEST(OpacityRules, EveryFlagCombination) {
  int checked = 0;
  for (bool attached : {false, true})
    for (int st = 0; st < 4; ++st)
      for (bool geomOpaque : {false, true})
        for (uint32_t inst : kInstanceOverrides)
          for (bool inst2 : {false, true})
            for (bool disable : {false, true})
              for (uint32_t facing :
                   {0u, kInstanceTriangleFacingCullDisable | kInstanceTriangleFlipFacing})
                for (uint32_t rayFlag : kRayOpacityFlags)
                  for (bool ray2 : {false, true})
                    for (uint32_t other :
                         {0u, kRayTerminateOnFirstHit | kRayCullBackFacingTriangles |
                                  kRaySkipAabbs | kRaySkipClosestHitShader}) {
                      const uint32_t instanceFlags =
                          inst | facing |
                          (inst2 ? uint32_t(kInstanceForceOpacityMicromap2State) : 0u) |
                          (disable ? uint32_t(kInstanceDisableOpacityMicromaps) : 0u);
                      const uint32_t rayFlags =
                          rayFlag | other | (ray2 ? uint32_t(kRayForceOpacityMicromap2State) : 0u);
                      O expected;
                      if (!attached || disable) {
                        expected = expectedAfterOverrides(geomOpaque, inst, rayFlag);
                      } else {
                        const Base b = stateTable(S(st), inst2 || ray2);
                        expected = b == Base::kIgnored
                                       ? O::kIgnored
                                       : expectedAfterOverrides(b == Base::kOpaque, inst, rayFlag);
                      }
                      TriangleOpacity op{attached, S(st), geomOpaque};
                      ASSERT_EQ(classifyTriangleCandidate(op, instanceFlags, rayFlags), expected)
                          << "attached " << attached << " state " << st << " geomOpaque "
                          << geomOpaque << " instance 0x" << std::hex << instanceFlags << " ray 0x"
                          << rayFlags;
                      ++checked;
                    }
  EXPECT_EQ(checked, 2 * 4 * 2 * 4 * 2 * 2 * 2 * 5 * 2 * 2);
}

// The conformance suite's shapes, spelled out (docs/semantics.md section 6).
TEST(OpacityRules, ConformanceShapes) {
  const TriangleOpacity unknownT{true, S::kUnknownTransparent, false};
  const TriangleOpacity unknownO{true, S::kUnknownOpaque, false};
  const TriangleOpacity transparent{true, S::kTransparent, true};
  // A transparent micro-triangle stays ignored whatever forces opacity.
  EXPECT_EQ(classifyTriangleCandidate(transparent, kInstanceForceOpaque, kRayOpaque), O::kIgnored);
  // Unknown states reach the shader...
  EXPECT_EQ(classifyTriangleCandidate(unknownT, 0, 0), O::kNonOpaque);
  EXPECT_EQ(classifyTriangleCandidate(unknownO, 0, 0), O::kNonOpaque);
  // ...unless forced to 2 states, by the instance or the ray.
  EXPECT_EQ(classifyTriangleCandidate(unknownT, kInstanceForceOpacityMicromap2State, 0),
            O::kIgnored);
  EXPECT_EQ(classifyTriangleCandidate(unknownO, 0, kRayForceOpacityMicromap2State), O::kOpaque);
  // The ray's flag beats the instance's.
  EXPECT_EQ(classifyTriangleCandidate(unknownO, kInstanceForceOpaque, kRayNoOpaque), O::kNonOpaque);
  EXPECT_EQ(classifyTriangleCandidate(unknownT, kInstanceForceNoOpaque, kRayOpaque), O::kOpaque);
  // Disabled micromaps fall back to the geometry's flag.
  EXPECT_EQ(
      classifyTriangleCandidate({true, S::kTransparent, true}, kInstanceDisableOpacityMicromaps, 0),
      O::kOpaque);
  // Culling after the overrides.
  EXPECT_EQ(classifyTriangleCandidate({true, S::kOpaque, false}, 0, kRayCullOpaque), O::kCulled);
  EXPECT_EQ(classifyTriangleCandidate(unknownO, 0, kRayCullNoOpaque), O::kCulled);
  EXPECT_EQ(classifyTriangleCandidate(unknownO, kInstanceForceOpaque, kRayCullNoOpaque),
            O::kOpaque);
}

TEST(OpacityRules, AabbsObeyOverridesAndCulls) {
  EXPECT_EQ(classifyAabbCandidate(false, 0, 0), O::kNonOpaque);
  EXPECT_EQ(classifyAabbCandidate(true, 0, 0), O::kOpaque);
  EXPECT_EQ(classifyAabbCandidate(false, kInstanceForceOpaque, 0), O::kOpaque);
  EXPECT_EQ(classifyAabbCandidate(true, kInstanceForceOpaque, kRayNoOpaque), O::kNonOpaque);
  EXPECT_EQ(classifyAabbCandidate(true, 0, kRayCullOpaque), O::kCulled);
  // Micromap flags do not touch AABBs.
  EXPECT_EQ(classifyAabbCandidate(
                false, kInstanceDisableOpacityMicromaps | kInstanceForceOpacityMicromap2State,
                kRayForceOpacityMicromap2State),
            O::kNonOpaque);
}

TEST(OpacityRules, ExclusiveRayFlags) {
  EXPECT_TRUE(rayOpacityFlagsAreExclusive(kRayOpaque | kRayTerminateOnFirstHit));
  EXPECT_FALSE(rayOpacityFlagsAreExclusive(kRayOpaque | kRayCullNoOpaque));
  EXPECT_FALSE(rayOpacityFlagsAreExclusive(kRayNoOpaque | kRayCullOpaque));
}
