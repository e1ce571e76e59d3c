#version 460
// The lowering pass's library: glsl/ommx/ray_query.glsl compiled once at
// build time per backend — the runtime's table buffer (default) or, with
// OMMX_LIBRARY_REGISTRY defined, the layer's registry. main() only keeps the
// exported helpers alive; the pass copies ommxFilterCandidate,
// ommxRayQueryProceed, ommxCandidateAabbOpaque, ommxDriverRayFlags and the
// hit-attribute helpers (with what they use) into the shaders it lowers.
#extension GL_EXT_ray_query : require
#extension GL_GOOGLE_include_directive : require
#ifdef OMMX_LIBRARY_REGISTRY
#include "ommx/registry.glsl"
#endif
#include "ommx/ray_query.glsl"

layout(local_size_x = 1) in;
layout(set = 0, binding = 1) uniform accelerationStructureEXT ommxLibraryScene;
layout(set = 0, binding = 2, std430) buffer OmmxLibrarySink { uint ommxLibrarySink[]; };

void main() {
  rayQueryEXT q;
  rayQueryInitializeEXT(q, ommxLibraryScene, 0u, 0xFFu, vec3(0.0), 0.0, vec3(1.0), 1.0);
  uint flags = ommxLibrarySink[0];
  ommxLibrarySink[1] = ommxRayQueryProceed(q, flags, flags != 0u) ? 1u : 0u;
  ommxLibrarySink[2] = ommxCandidateAabbOpaque(q, flags) ? 1u : 0u;
  ommxLibrarySink[5] = ommxFilterCandidate(q, flags, flags != 1u) ? 1u : 0u;
  ommxLibrarySink[3] = uint(ommxCandidateGeometryIndex(q) + ommxCommittedGeometryIndex(q) +
                            ommxCandidatePrimitiveIndex(q) + ommxCommittedPrimitiveIndex(q));
  ommxLibrarySink[4] = ommxDriverRayFlags(flags, flags != 2u);
  ommxLibrarySink[6] = uint(ommxCandidateCustomIndex(q) + ommxCommittedCustomIndex(q));
}
