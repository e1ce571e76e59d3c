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
// The backend: the runtime's table buffer unless the shader included the
// layer's registry (ommx/registry.glsl) first. Either brings
// ommx/candidate.glsl, which holds the classification; everything below is a
// thin wrapper feeding it a ray query's candidate.
#ifndef OMMX_BACKEND_GLSL
#include "ommx/tables.glsl"
#endif

// OMMX_RAY_FLAGS_EMULATED (ommx/constants.h): the ray flags the driver must
// not see; the helpers apply them instead.

// What a conforming implementation does with the current candidate.
uint ommxCandidateOutcome(rayQueryEXT q, uint rayFlags, bool micromapsEnabled) {
  bool triangle =
      rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT;
  // CandidateAABBOpaque is only asked of AABB candidates.
  bool aabbOpaque = !triangle && rayQueryGetIntersectionCandidateAABBOpaqueEXT(q);
  return ommxOutcomeOf(uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, false)),
                       uint(rayQueryGetIntersectionInstanceIdEXT(q, false)),
                       uint(rayQueryGetIntersectionGeometryIndexEXT(q, false)),
                       uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false)),
                       rayQueryGetIntersectionBarycentricsEXT(q, false), triangle, aabbOpaque,
                       rayFlags, micromapsEnabled);
}

// ---- The application's view of a hit -----------------------------------------
// The pass replaces rayQueryGetIntersection{GeometryIndex,PrimitiveIndex}EXT
// (q, committed) by these where the runtime partitioned geometry (table
// mode), and rayQueryGetIntersectionInstanceCustomIndexEXT by these where
// the layer moved the custom index into its registry (layer mode).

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
int ommxCandidateCustomIndex(rayQueryEXT q) {
  return int(ommxAppCustomIndexOf(uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, false)),
                                  uint(rayQueryGetIntersectionInstanceIdEXT(q, false))));
}
int ommxCommittedCustomIndex(rayQueryEXT q) {
  return int(ommxAppCustomIndexOf(uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true)),
                                  uint(rayQueryGetIntersectionInstanceIdEXT(q, true))));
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
  uint outcome = ommxCandidateOutcome(q, rayFlags, micromapsEnabled);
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
  return ommxCandidateOutcome(q, rayFlags, true) == OMMX_OUTCOME_OPAQUE;
}

// For shaders written by hand (debug views, custom traversal): the micromap
// state of the current candidate. False when the candidate is an AABB or its
// geometry has no micromap (then `state` is undefined); for a special index,
// the state it stands for.
bool ommxCandidateMicromapState(rayQueryEXT q, out uint state) {
  state = OMMX_STATE_TRANSPARENT;
  if (rayQueryGetIntersectionTypeEXT(q, false) != gl_RayQueryCandidateIntersectionTriangleEXT)
    return false;
  uint instanceFlags;
  bool attached, geometryOpaque;
  if (!ommxCandidateSource(uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, false)),
                           uint(rayQueryGetIntersectionInstanceIdEXT(q, false)),
                           uint(rayQueryGetIntersectionGeometryIndexEXT(q, false)),
                           uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false)),
                           rayQueryGetIntersectionBarycentricsEXT(q, false), true, true,
                           instanceFlags, attached, state, geometryOpaque))
    return false;
  return attached;
}

#endif  // OMMX_RAY_QUERY_GLSL
