#version 460
// A shader written by hand against the ommx GLSL include (no lowering): it
// traces plain ray queries over the emulated scene and asks the tables for
// each candidate's micromap state, e.g. for a debug view. Records, per ray,
// 1 + state of the first triangle candidate with a micromap, else 0.
#extension GL_EXT_ray_query : require
#extension GL_GOOGLE_include_directive : require
#define OMMX_TABLES_SET 1
#define OMMX_TABLES_BINDING 0
#include "ommx/ray_query.glsl"
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
struct Ray { vec2 point; float z; uint flags; };
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { uint results[]; };
layout(push_constant) uniform P { uint count; } pc;
void main() {
  uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  if (i >= pc.count) return;
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, gl_RayFlagsNoOpaqueEXT, 0xFF, vec3(rays[i].point, rays[i].z), 0.0, vec3(0, 0, -1), 2.0);
  uint result = 0u;
  while (rayQueryProceedEXT(q)) {
    uint state;
    if (result == 0u && ommxCandidateMicromapState(q, state)) result = 1u + state;
  }
  results[i] = result;
}
