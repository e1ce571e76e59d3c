// ommx candidate classification: the one place that decides what traversal
// does with a candidate, for every way a lowered shader meets one (ray
// queries: ommx/ray_query.glsl; ray tracing pipelines: any-hit and
// intersection shaders, which have no rayQueryEXT). Every function here takes
// plain values — what the driver reports about the candidate — so a stage
// can call it with its built-ins (gl_InstanceCustomIndexEXT, gl_InstanceID,
// gl_GeometryIndexEXT, gl_PrimitiveID, barycentrics, gl_IncomingRayFlagsEXT).
//
// Where the records come from is the backend's business. Include a backend,
// not this file: ommx/tables.glsl (the runtime's table buffer, a descriptor)
// or ommx/registry.glsl (the layer's registry, device addresses). Each
// includes this file after defining
//
//   bool ommxCandidateSource(uint driverCustomIndex, uint instanceId,
//                            uint geometryIndex, uint primitive, vec2 bary,
//                            bool triangle, bool micromapsEnabled,
//                            out uint instanceFlags, out bool micromapAttached,
//                            out uint state, out bool geometryOpaque)
//       false when the driver's own view of the candidate's opacity is exact
//       (no record, or no micromap and unchanged instance flags); else the
//       application's instance flags and where the opacity comes from (state
//       and micromapAttached only for triangles, when micromaps apply);
//   uint ommxAppCustomIndexOf(uint driverCustomIndex, uint instanceId)
//       the application's instance custom index;
//   int ommxAppGeometryIndex(uint instanceId, int geometryIndex),
//   int ommxAppPrimitiveIndex(uint instanceId, int geometryIndex, int primitive)
//       the application's view of a hit's geometry and primitive;
//   bool ommxDriverReturnsAll(bool micromapsEnabled)
//       whether the driver must be asked for every candidate (NoOpaque).
#ifndef OMMX_CANDIDATE_GLSL
#define OMMX_CANDIDATE_GLSL

#ifndef OMMX_BACKEND_GLSL
#error "include ommx/tables.glsl or ommx/registry.glsl, which include ommx/candidate.glsl"
#endif

// What a conforming implementation does with a candidate the driver found
// (OMMX_OUTCOME_*). `driverAabbOpaque` is the driver's
// CandidateAABBOpaque for an AABB candidate (unused for triangles); the
// other attributes are the driver's, unmapped.
uint ommxOutcomeOf(uint driverCustomIndex, uint instanceId, uint geometryIndex, uint primitive,
                   vec2 bary, bool triangle, bool driverAabbOpaque, uint rayFlags,
                   bool micromapsEnabled) {
  // One classification at the end, fed by whichever source applies: fewer
  // paths through this function keep SIMD lanes together.
  uint instanceFlags, state;
  bool attached, opaque;
  if (!ommxCandidateSource(driverCustomIndex, instanceId, geometryIndex, primitive, bary, triangle,
                           micromapsEnabled, instanceFlags, attached, state, opaque)) {
    // The driver's opacity is exact but for the ray flags it did not get. A
    // triangle it returned is non-opaque in its view.
    opaque = !triangle && driverAabbOpaque;
    instanceFlags = 0u;
    attached = false;
  }
  // AABBs and triangles without a micromap: attached is false, so this is
  // ommxClassifyAabb / the geometry-opacity rule.
  return ommxClassifyTriangle(attached, state, opaque, instanceFlags, rayFlags);
}

// The flags the driver gets for a ray the application traced with
// `rayFlags`: those the helpers apply themselves (OMMX_RAY_FLAGS_EMULATED)
// removed, and NoOpaque added where the driver must return every candidate.
uint ommxDriverRayFlags(uint rayFlags, bool micromapsEnabled) {
  return (rayFlags & ~OMMX_RAY_FLAGS_EMULATED) |
         (ommxDriverReturnsAll(micromapsEnabled) ? OMMX_RAY_NO_OPAQUE : 0u);
}

#endif  // OMMX_CANDIDATE_GLSL
