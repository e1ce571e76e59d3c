// The body of the conformance case shape (see omm_shape.comp), shared by the
// EXT and KHR variants.
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
struct Ray { vec2 point; float z; uint flags; };
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { uint results[]; };
layout(push_constant) uniform P { uint count; } pc;

void main() {
  // Large ray counts are dispatched as rows of gl_NumWorkGroups.x groups.
  uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  if (i >= pc.count) return;
  Ray r = rays[i];
  rayQueryEXT q;
#ifdef OMM_FLAGS
  // Constant flags, folded by the compiler (glslang 12 emits 0x400 as a plain constant).
  rayQueryInitializeEXT(q, scene, OMM_FLAGS, 0xFF, vec3(r.point, r.z), 0.0, vec3(0, 0, -1), 2.0);
#else
  rayQueryInitializeEXT(q, scene, r.flags, 0xFF, vec3(r.point, r.z), 0.0, vec3(0, 0, -1), 2.0);
#endif
  uint result = 0u;
  while (rayQueryProceedEXT(q))
    if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT)
      result = 1u;
  if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT)
    result = 2u;
  if (rayQueryGetRayFlagsEXT(q) != r.flags) result |= 0x100u;
  results[i] = result;
}
