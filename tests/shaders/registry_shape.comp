#version 460
// The conformance case shape (omm_shape.comp) for layer mode: one ray
// straight down per sample point, never confirming. results[2i]: 2 if a
// triangle was committed (opaque), else 1 if rayQueryProceedEXT returned a
// triangle candidate (non-opaque), else 0; bit 8 flags a
// rayQueryGetRayFlagsEXT that does not return what the ray passed.
// results[2i + 1]: the instance custom index of the committed triangle, else
// of the last triangle candidate, else ~0u — the application's, which the
// layer keeps in its registry (the TLAS holds the layer's slot).
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
struct Ray { vec2 point; float z; uint flags; };
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { uint results[]; };
layout(push_constant) uniform P { uint count; } pc;

void main() {
  uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  if (i >= pc.count) return;
  Ray r = rays[i];
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, r.flags, 0xFF, vec3(r.point, r.z), 0.0, vec3(0, 0, -1), 2.0);
  uint result = 0u;
  uint customIndex = ~0u;
  while (rayQueryProceedEXT(q))
    if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT) {
      result = 1u;
      customIndex = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, false));
    }
  if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
    result = 2u;
    customIndex = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true));
  }
  if (rayQueryGetRayFlagsEXT(q) != r.flags) result |= 0x100u;
  results[2u * i] = result;
  results[2u * i + 1u] = customIndex;
}
