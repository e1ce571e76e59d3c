// ommx ray-tracing-pipeline helpers: what the lowering pass links into
// any-hit and intersection shaders (docs/ray-tracing.md). They feed the one
// classification, ommxOutcomeOf (ommx/candidate.glsl), with the built-ins the
// stage has instead of a rayQueryEXT, and undo the flag carrier
// (ommx/ray_flags_carrier.h).
#ifndef OMMX_RAY_TRACING_GLSL
#define OMMX_RAY_TRACING_GLSL

#include "ommx/ray_flags_carrier.h"
// The backend: the runtime's table buffer unless the shader included the
// layer's registry (ommx/registry.glsl) first.
#ifndef OMMX_BACKEND_GLSL
#include "ommx/tables.glsl"
#endif

// The flags the application traced with, from what IncomingRayFlagsKHR
// returns in a lowered pipeline.
uint ommxAppRayFlags(uint incoming) {
  return (incoming & ~OMMX_RAY_CARRIER_MASK) ^
         ((incoming & OMMX_RAY_CARRIER_MASK) >> OMMX_RAY_CARRIER_SHIFT);
}

// What a lowered OpTraceRayKHR hands the driver in a pipeline without
// micromaps (with them the pass folds or inlines the carrier alone): where
// driver geometry is opaque only by its micromap, NoOpaque, marked as not
// the application's, so the any-hit prologue sees every candidate.
uint ommxTraceRayFlags(uint flags, bool micromapsEnabled) {
  uint carried = (flags & ~OMMX_RAY_FLAGS_EMULATED) |
                 ((flags & OMMX_RAY_FLAGS_EMULATED) << OMMX_RAY_CARRIER_SHIFT);
  if (ommxDriverReturnsAll(micromapsEnabled) && (flags & OMMX_RAY_NO_OPAQUE) == 0u)
    carried |= OMMX_RAY_NO_OPAQUE | OMMX_RAY_CARRIER_ADDED_NO_OPAQUE;
  return carried;
}

// The any-hit prologue's decision for the current candidate. `hitKind` is
// gl_HitKindEXT (0xFE/0xFF for triangles), `incoming` IncomingRayFlagsKHR as
// the driver reports it. The driver calls any-hit only for candidates it
// holds non-opaque, so that is its view of an AABB hit.
uint ommxAnyHitOutcome(uint customIndex, uint instance, uint geometryIndex, uint primitive,
                       vec2 bary, uint hitKind, uint incoming, bool micromapsEnabled) {
  bool triangle = hitKind == 0xFEu || hitKind == 0xFFu;
  return ommxOutcomeOf(customIndex, instance, geometryIndex, primitive, bary, triangle, false,
                       ommxAppRayFlags(incoming), micromapsEnabled);
}

#ifdef OMMX_TABLES_GLSL
// An intersection shader cannot ask the driver whether its AABB is opaque;
// the tables record every BLAS with AABBs (SceneTables), so the driver's view
// — the geometry's flag under the instance's overrides, before ray flags —
// comes from them. False (`known` false) for an instance they do not describe.
bool ommxAabbDriverOpaque(uint instance, uint geometryIndex, out bool known) {
  known = false;
  uint instanceCount = ommxWords[OMMX_HEADER_INSTANCE_COUNT];
  if (instance >= instanceCount) return false;
  uint geometry = ommxGeometryRecord(instance, geometryIndex);
  if (geometry == ~0u) return false;
  known = true;
  bool opaque = (ommxWords[geometry + OMMX_GEOMETRY_FLAGS] & OMMX_GEOMETRY_OPAQUE) != 0u;
  uint instanceFlags = ommxInstanceFlagsWord(instance, instanceCount);
  return ommxOverrideAndCull(opaque, instanceFlags, 0u) == OMMX_OUTCOME_OPAQUE;
}

// The intersection prologue's decision for the current AABB: CULLED when
// CullOpaque / CullNoOpaque drop it after the instance and ray overrides
// (the driver saw neither Opaque nor CullNoOpaque). An AABB the tables do
// not describe is never culled here.
uint ommxIntersectionOutcome(uint customIndex, uint instance, uint geometryIndex, uint incoming) {
  bool known;
  bool opaque = ommxAabbDriverOpaque(instance, geometryIndex, known);
  if (!known) return OMMX_OUTCOME_NON_OPAQUE;
  return ommxOutcomeOf(customIndex, instance, geometryIndex, 0u, vec2(0.0), false, opaque,
                       ommxAppRayFlags(incoming), true);
}
#endif

#endif  // OMMX_RAY_TRACING_GLSL
