#version 460
// The same case shape as omm_shape.comp, with the ray queries the pass must
// follow through a program: a global array of ray queries, a local one,
// access chains, a helper function taking the query, nested loops. (glslang
// 12 passes an array element to a function as an access chain, which
// spirv-val rejects, so the array is indexed inside the helpers instead.)
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
struct Ray { vec2 point; float z; uint flags; };
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { uint results[]; };
layout(push_constant) uniform P { uint count; } pc;

rayQueryEXT globalQueries[2];

void start(rayQueryEXT q, Ray r) {
  rayQueryInitializeEXT(q, scene, r.flags, 0xFF, vec3(r.point, r.z), 0.0, vec3(0, 0, -1), 2.0);
}

uint classify(rayQueryEXT q, uint expectedFlags) {
  uint result = 0u;
  bool more = true;
  while (more) {
    for (int k = 0; k < 2 && more; ++k) {
      more = rayQueryProceedEXT(q);
      if (more && rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT)
        result = 1u;
    }
  }
  if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT)
    result = 2u;
  if (rayQueryGetRayFlagsEXT(q) != expectedFlags) result |= 0x100u;
  return result;
}

void main() {
  // Large ray counts are dispatched as rows of gl_NumWorkGroups.x groups.
  uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  if (i >= pc.count) return;
  Ray r = rays[i];
  rayQueryEXT local;
  uint which = i % 3u;
  uint result;
  if (which == 0u) {
    start(local, r);
    result = classify(local, r.flags);
  } else {
    uint k = which - 1u;
    rayQueryInitializeEXT(globalQueries[k], scene, r.flags, 0xFF, vec3(r.point, r.z), 0.0,
                          vec3(0, 0, -1), 2.0);
    result = 0u;
    while (rayQueryProceedEXT(globalQueries[k]))
      if (rayQueryGetIntersectionTypeEXT(globalQueries[k], false) ==
          gl_RayQueryCandidateIntersectionTriangleEXT)
        result = 1u;
    if (rayQueryGetIntersectionTypeEXT(globalQueries[k], true) ==
        gl_RayQueryCommittedIntersectionTriangleEXT)
      result = 2u;
    if (rayQueryGetRayFlagsEXT(globalQueries[k]) != r.flags) result |= 0x100u;
  }
  results[i] = result;
}
