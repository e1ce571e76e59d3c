#version 460
// The ray-tracing lowering's library: glsl/ommx/ray_tracing.glsl compiled once
// at build time. main() only keeps the exported helpers alive; the pass copies
// ommxAnyHitOutcome and ommxIntersectionOutcome (with what they use) into the
// any-hit and intersection shaders it lowers, and ommxAppGeometryIndex /
// ommxAppPrimitiveIndex into hit stages that read gl_GeometryIndexEXT or
// gl_PrimitiveID (partitioned geometry), and ommxTraceRayFlags into traces
// of pipelines without micromaps; with OMMX_LIBRARY_REGISTRY (layer mode)
// the same helpers over the layer's registry, and ommxAppCustomIndexOf into
// hit stages that read gl_InstanceCustomIndexEXT.
#extension GL_GOOGLE_include_directive : require
#ifdef OMMX_LIBRARY_REGISTRY
#include "ommx/registry.glsl"
#endif
#include "ommx/ray_tracing.glsl"

layout(local_size_x = 1) in;
layout(set = 0, binding = 2, std430) buffer OmmxLibrarySink { uint ommxLibrarySink[]; };

void main() {
  uint v = ommxLibrarySink[0];
  ommxLibrarySink[1] =
      ommxAnyHitOutcome(v, v + 1u, v + 2u, v + 3u, vec2(0.25), v + 4u, v + 5u, v != 6u);
  ommxLibrarySink[2] = ommxIntersectionOutcome(v, v + 1u, v + 2u, v + 3u);
  ommxLibrarySink[3] = uint(ommxAppGeometryIndex(v, int(v)) + ommxAppPrimitiveIndex(v, int(v), 1));
  ommxLibrarySink[4] = ommxTraceRayFlags(v, v != 7u);
  ommxLibrarySink[5] = ommxAppCustomIndexOf(v, v + 1u);
}
