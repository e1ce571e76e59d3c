// ommx ray-tracing-pipeline helpers: what the lowering pass links into
// any-hit and intersection shaders (docs/ray-tracing.md). They classify the
// candidate of the current invocation from plain values — the builtins the
// stage reads — with the same rules and table lookup as the ray-query path.
//
// ommxOutcomeOfCandidate is deliberately a function of plain values: the
// ray-query path's lookup is being rewritten into the same shape (a second
// backend reads the layer's registry), and this file switches to that
// function when it lands, keeping only the stage-specific parts below.
#ifndef OMMX_RAY_TRACING_GLSL
#define OMMX_RAY_TRACING_GLSL

#include "ommx/ray_flags_carrier.h"
#include "ommx/tables.glsl"

// The flags the application traced with, from what IncomingRayFlagsKHR
// returns in a lowered pipeline (ommx/ray_flags_carrier.h).
uint ommxAppRayFlags(uint incoming) {
  return (incoming & ~OMMX_RAY_CARRIER_MASK) |
         ((incoming & OMMX_RAY_CARRIER_MASK) >> OMMX_RAY_CARRIER_SHIFT);
}

// What a conforming implementation does with a candidate the driver handed
// to an any-hit or intersection shader. The driver only calls any-hit for
// candidates it holds non-opaque, so where the tables have no record of the
// geometry (an instance without micromaps), the driver's view is exact but
// for the ray flags it did not get, which ommxClassifyTriangle re-applies.
uint ommxOutcomeOfCandidate(uint instance, uint geometryIndex, uint primitive, vec2 bary,
                            bool triangle, uint rayFlags, bool micromapsEnabled) {
  uint instanceFlags = ommxInstanceFlagsWord(instance, ommxWords[OMMX_HEADER_INSTANCE_COUNT]);
  uint geometry = ~0u;
  if ((instanceFlags & OMMX_INSTANCE_NEEDS_LOOKUP) != 0u || ommxDriverReturnsAll(micromapsEnabled))
    geometry = ommxGeometryRecord(instance, geometryIndex);
  bool attached = false, opaque = false;
  uint state = OMMX_STATE_TRANSPARENT;
  if (geometry == ~0u) {
    instanceFlags = 0u;
  } else {
    uint geometryFlags = ommxWords[geometry + OMMX_GEOMETRY_FLAGS];
    opaque = (geometryFlags & OMMX_GEOMETRY_OPAQUE) != 0u;
    primitive = ommxAppPrimitive(geometry, geometryFlags, primitive);
    if (triangle && micromapsEnabled)
      ommxTriangleOpacity(geometry, primitive, bary, attached, state, opaque);
  }
  return ommxClassifyTriangle(attached, state, opaque, instanceFlags, rayFlags);
}

// The any-hit prologue's decision for the current candidate. `hitKind` is
// gl_HitKindEXT (0xFE/0xFF for triangles), `incoming` IncomingRayFlagsKHR as
// the driver reports it.
uint ommxAnyHitOutcome(uint instance, uint geometryIndex, uint primitive, vec2 bary, uint hitKind,
                       uint incoming, bool micromapsEnabled) {
  bool triangle = hitKind == 0xFEu || hitKind == 0xFFu;
  return ommxOutcomeOfCandidate(instance, geometryIndex, primitive, bary, triangle,
                                ommxAppRayFlags(incoming), micromapsEnabled);
}

// The intersection prologue's decision for the current AABB: CULLED when
// CullOpaque / CullNoOpaque drop it after the instance and ray overrides
// (the driver saw neither Opaque nor CullNoOpaque). Needs the geometry's
// record for its opaque flag (SceneTables records every BLAS with AABBs);
// without one the AABB is never culled here.
uint ommxIntersectionOutcome(uint instance, uint geometryIndex, uint incoming) {
  if (instance >= ommxWords[OMMX_HEADER_INSTANCE_COUNT]) return OMMX_OUTCOME_NON_OPAQUE;
  uint geometry = ommxGeometryRecord(instance, geometryIndex);
  if (geometry == ~0u) return OMMX_OUTCOME_NON_OPAQUE;
  uint instanceFlags = ommxWords[OMMX_HEADER_WORDS + instance * OMMX_INSTANCE_WORDS];
  bool opaque = (ommxWords[geometry + OMMX_GEOMETRY_FLAGS] & OMMX_GEOMETRY_OPAQUE) != 0u;
  return ommxClassifyAabb(opaque, instanceFlags, ommxAppRayFlags(incoming));
}

#endif  // OMMX_RAY_TRACING_GLSL
