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

// An intersection shader cannot ask the driver whether its AABB is opaque,
// so each backend gives the driver's view — the geometry's flag under the
// instance's overrides, before ray flags — from its records; `known` false
// (never culled) for an AABB they do not describe.
#ifdef OMMX_TABLES_GLSL
// The tables record every BLAS with AABBs (SceneTables).
bool ommxAabbDriverOpaque(uint driverCustomIndex, uint instance, uint geometryIndex,
                          out bool known) {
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
#else
// The registry: slot -> instance record (the application's flags, the BLAS
// entry) -> the AABB geometry's record. Unlike ommxCandidateSource this does
// not stop at instances without micromaps: an AABB BLAS never has them, yet
// CullNoOpaque (which the driver did not get) needs its opacity. The layer's
// AABB geometry records are OMMX_GEOMETRY_IS_AABBS | OMMX_GEOMETRY_OPAQUE;
// a BLAS whose entry has none (geometry count 0) is not described.
bool ommxAabbDriverOpaque(uint driverCustomIndex, uint instance, uint geometryIndex,
                          out bool known) {
  known = false;
  uvec4 record;
  if (!ommxRegInstanceRecord(driverCustomIndex, instance, record)) return false;
  uvec2 blas = OMMX_REG_ADDRESS_FIELD(record, 0u, OMMX_REG_I_BLAS);
  if (ommxRegIsNull(blas)) return false;
  uvec4 entry = ommxRegLoad4(blas, OMMX_REG_B_GEOMETRIES);
  uvec2 geometries = OMMX_REG_ADDRESS_FIELD(entry, OMMX_REG_B_GEOMETRIES, OMMX_REG_B_GEOMETRIES);
  if (ommxRegIsNull(geometries) ||
      geometryIndex >= OMMX_REG_FIELD(entry, OMMX_REG_B_GEOMETRIES, OMMX_REG_B_GEOMETRY_COUNT))
    return false;
  uint flags = ommxRegLoad(ommxRegAddress(geometries, geometryIndex, OMMX_REG_GEOMETRY_BYTES, 0u),
                           OMMX_REG_G_FLAGS);
  if ((flags & OMMX_GEOMETRY_IS_AABBS) == 0u) return false;
  known = true;
  uint instanceFlags = OMMX_REG_FIELD(record, 0u, OMMX_REG_I_CUSTOM_INDEX_FLAGS) >> 24u;
  return ommxOverrideAndCull((flags & OMMX_GEOMETRY_OPAQUE) != 0u, instanceFlags, 0u) ==
         OMMX_OUTCOME_OPAQUE;
}
#endif

// The intersection prologue's decision for the current AABB: CULLED when
// CullOpaque / CullNoOpaque drop it after the instance and ray overrides
// (the driver saw neither Opaque nor CullNoOpaque). An AABB the backend does
// not describe is never culled here.
uint ommxIntersectionOutcome(uint customIndex, uint instance, uint geometryIndex, uint incoming) {
  bool known;
  bool opaque = ommxAabbDriverOpaque(customIndex, instance, geometryIndex, known);
  if (!known) return OMMX_OUTCOME_NON_OPAQUE;
  return ommxOutcomeOf(customIndex, instance, geometryIndex, 0u, vec2(0.0), false, opaque,
                       ommxAppRayFlags(incoming), true);
}

#endif  // OMMX_RAY_TRACING_GLSL
