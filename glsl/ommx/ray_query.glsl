// ommx ray-query helpers: the traversal side of the emulation. The lowering
// pass follows the application's loop condition rayQueryProceedEXT(q) by
// ommxFilterCandidate(q, flags, on), replaces any other rayQueryProceedEXT(q)
// by ommxRayQueryProceed(q, flags, on), and
// rayQueryGetIntersectionCandidateAABBOpaqueEXT(q) by
// ommxCandidateAabbOpaque(q, flags), where `flags` are the ray flags the
// application passed (the driver got them without OpaqueKHR, CullNoOpaqueKHR
// and ForceOpacityMicromap2State, which would stop micromap candidates from
// reaching these functions) and `on` says whether micromaps apply (EXT
// semantics, or the KHR OpacityMicromapIdKHR value).
#ifndef OMMX_RAY_QUERY_GLSL
#define OMMX_RAY_QUERY_GLSL

#extension GL_EXT_ray_query : require
#include "ommx/tables.glsl"

// OMMX_RAY_FLAGS_EMULATED (ommx/constants.h): the ray flags the driver must
// not see; the helpers apply them instead.

// What a conforming implementation does with the current candidate.
uint ommxCandidateOutcome(rayQueryEXT q, uint rayFlags, bool micromapsEnabled, uint instanceCount) {
  // One classification at the end, fed by whichever source applies: fewer
  // paths through this loop body keep SIMD lanes together.
  uint instance = uint(rayQueryGetIntersectionInstanceIdEXT(q, false));
  bool triangle =
      rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT;
  uint instanceFlags = ommxInstanceFlagsWord(instance, instanceCount);
  uint geometry = ~0u;
  if ((instanceFlags & OMMX_INSTANCE_NEEDS_LOOKUP) != 0u || ommxDriverReturnsAll(micromapsEnabled))
    geometry = ommxGeometryRecord(instance, uint(rayQueryGetIntersectionGeometryIndexEXT(q, false)));
  bool attached = false, opaque;
  uint state = OMMX_STATE_TRANSPARENT;
  if (geometry == ~0u) {
    // No micromap and unchanged instance flags: the driver's opacity is
    // exact but for the ray flags it did not get. A triangle it returned is
    // non-opaque in its view.
    opaque = !triangle && rayQueryGetIntersectionCandidateAABBOpaqueEXT(q);
    instanceFlags = 0u;
  } else {
    uint geometryFlags = ommxWords[geometry + OMMX_GEOMETRY_FLAGS];
    opaque = (geometryFlags & OMMX_GEOMETRY_OPAQUE) != 0u;
    uint primitive = uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false));
    primitive = ommxAppPrimitive(geometry, geometryFlags, primitive);
    if (triangle && micromapsEnabled)
      ommxTriangleOpacity(geometry, primitive, rayQueryGetIntersectionBarycentricsEXT(q, false), attached,
                          state, opaque);
  }
  // AABBs and triangles without a micromap: attached is false, so this is
  // ommxClassifyAabb / the geometry-opacity rule.
  return ommxClassifyTriangle(attached, state, opaque, instanceFlags, rayFlags);
}

// ---- The application's view of partitioned geometry -------------------------
// The pass replaces rayQueryGetIntersection{GeometryIndex,PrimitiveIndex}EXT
// (q, committed) by these. Barycentrics need no mapping: partitions move
// whole triangles. Hits of instances without partitions cost the instance
// record's flags word.

// The geometry record of a hit on partitioned geometry, or ~0u.
uint ommxRemapRecord(uint instance, uint geometryIndex) {
  uint flags = ommxInstanceFlagsWord(instance, ommxWords[OMMX_HEADER_INSTANCE_COUNT]);
  if ((flags & OMMX_INSTANCE_REMAPS) == 0u) return ~0u;
  return ommxGeometryRecord(instance, geometryIndex);
}

int ommxAppGeometryIndex(uint instance, int geometryIndex) {
  uint record = ommxRemapRecord(instance, uint(geometryIndex));
  return record == ~0u ? geometryIndex : int(ommxWords[record + OMMX_GEOMETRY_APP_GEOMETRY]);
}

int ommxAppPrimitiveIndex(uint instance, int geometryIndex, int primitive) {
  uint record = ommxRemapRecord(instance, uint(geometryIndex));
  if (record == ~0u) return primitive;
  return int(ommxAppPrimitive(record, ommxWords[record + OMMX_GEOMETRY_FLAGS], uint(primitive)));
}

int ommxCandidateGeometryIndex(rayQueryEXT q) {
  return ommxAppGeometryIndex(uint(rayQueryGetIntersectionInstanceIdEXT(q, false)),
                              rayQueryGetIntersectionGeometryIndexEXT(q, false));
}
int ommxCommittedGeometryIndex(rayQueryEXT q) {
  return ommxAppGeometryIndex(uint(rayQueryGetIntersectionInstanceIdEXT(q, true)),
                              rayQueryGetIntersectionGeometryIndexEXT(q, true));
}
int ommxCandidatePrimitiveIndex(rayQueryEXT q) {
  return ommxAppPrimitiveIndex(uint(rayQueryGetIntersectionInstanceIdEXT(q, false)),
                               rayQueryGetIntersectionGeometryIndexEXT(q, false),
                               rayQueryGetIntersectionPrimitiveIndexEXT(q, false));
}
int ommxCommittedPrimitiveIndex(rayQueryEXT q) {
  return ommxAppPrimitiveIndex(uint(rayQueryGetIntersectionInstanceIdEXT(q, true)),
                               rayQueryGetIntersectionGeometryIndexEXT(q, true),
                               rayQueryGetIntersectionPrimitiveIndexEXT(q, true));
}

// The flags the driver gets for a ray query the application initialized
// with `rayFlags`: those the helpers apply themselves removed, and NoOpaque
// added where the driver must return every candidate (ommxDriverReturnsAll).
uint ommxDriverRayFlags(uint rayFlags, bool micromapsEnabled) {
  return (rayFlags & ~OMMX_RAY_FLAGS_EMULATED) |
         (ommxDriverReturnsAll(micromapsEnabled) ? OMMX_RAY_NO_OPAQUE : 0u);
}

// One candidate found by the driver's rayQueryProceedEXT, under micromaps:
// true when it is a candidate a native implementation returns; false when it
// was ignored, culled, or (opaque) committed here, ending traversal under
// TerminateOnFirstHit. The pass calls this right after the application's own
// proceed where that proceed is its loop's condition, so that skipped
// candidates go round the application's loop instead of a nested one: on
// SIMD drivers a nested loop keeps lanes whose candidate is ready idle until
// every lane's is, and the application's loop and ours then run apart.
bool ommxFilterCandidate(rayQueryEXT q, uint rayFlags, bool micromapsEnabled) {
  uint outcome =
      ommxCandidateOutcome(q, rayFlags, micromapsEnabled, ommxWords[OMMX_HEADER_INSTANCE_COUNT]);
  if (outcome == OMMX_OUTCOME_NON_OPAQUE) return true;
  if (outcome != OMMX_OUTCOME_OPAQUE) return false;
  if (rayQueryGetIntersectionTypeEXT(q, false) != gl_RayQueryCandidateIntersectionTriangleEXT)
    return true;  // AABB candidates always reach the shader
  rayQueryConfirmIntersectionEXT(q);
  if ((rayFlags & OMMX_RAY_TERMINATE_ON_FIRST_HIT) != 0u) rayQueryTerminateEXT(q);
  return false;
}

// rayQueryProceedEXT with micromaps, for any other use of proceed: true
// exactly for the candidates a native implementation returns.
bool ommxRayQueryProceed(rayQueryEXT q, uint rayFlags, bool micromapsEnabled) {
  while (rayQueryProceedEXT(q))
    if (ommxFilterCandidate(q, rayFlags, micromapsEnabled)) return true;
  return false;
}

// rayQueryGetIntersectionCandidateAABBOpaqueEXT after the instance and ray
// overrides the driver did not see.
bool ommxCandidateAabbOpaque(rayQueryEXT q, uint rayFlags) {
  return ommxCandidateOutcome(q, rayFlags, true, ommxWords[OMMX_HEADER_INSTANCE_COUNT]) ==
         OMMX_OUTCOME_OPAQUE;
}

// For shaders written by hand (debug views, custom traversal): the micromap
// state of the current candidate. False when the candidate is an AABB or its
// geometry has no micromap (then `state` is undefined); for a special index,
// the state it stands for.
bool ommxCandidateMicromapState(rayQueryEXT q, out uint state) {
  state = OMMX_STATE_TRANSPARENT;
  if (rayQueryGetIntersectionTypeEXT(q, false) != gl_RayQueryCandidateIntersectionTriangleEXT) return false;
  uint instance = uint(rayQueryGetIntersectionInstanceIdEXT(q, false));
  uint flags = ommxInstanceFlagsWord(instance, ommxWords[OMMX_HEADER_INSTANCE_COUNT]);
  if ((flags & OMMX_INSTANCE_NEEDS_LOOKUP) == 0u) return false;
  uint geometry = ommxGeometryRecord(instance, uint(rayQueryGetIntersectionGeometryIndexEXT(q, false)));
  if (geometry == ~0u) return false;
  uint primitive = uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false));
  primitive = ommxAppPrimitive(geometry, ommxWords[geometry + OMMX_GEOMETRY_FLAGS], primitive);
  bool attached, geometryOpaque;
  ommxTriangleOpacity(geometry, primitive, rayQueryGetIntersectionBarycentricsEXT(q, false), attached,
                      state, geometryOpaque);
  return attached;
}

#endif  // OMMX_RAY_QUERY_GLSL
