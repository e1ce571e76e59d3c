// The body every stage of the layer's traversal tests shares: an
// application's ray query, as it would ship, with nothing of ommx in it.
// One ray straight down (-z) per origin with the pushed ray flags (0x400
// among them, given dynamically), every triangle candidate confirmed; what
// traversal committed is written out.
#extension GL_EXT_ray_query : require

layout(set = 0, binding = 0) uniform accelerationStructureEXT tlas;
layout(set = 0, binding = 1, std430) readonly buffer Origins { vec4 origins[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { uvec4 results[]; };
layout(push_constant) uniform Push {
  uint rayFlags;
  uint resultBase;
} pc;

void traceOne(uint i) {
  if (i >= origins.length()) return;
  rayQueryEXT q;
  rayQueryInitializeEXT(q, tlas, pc.rayFlags, 0xFFu, origins[i].xyz, 0.0, vec3(0.0, 0.0, -1.0), 10.0);
  uint candidates = 0u;
  while (rayQueryProceedEXT(q)) {
    if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT) {
      ++candidates;
      rayQueryConfirmIntersectionEXT(q);
    }
  }
  uvec4 r = uvec4(0u, candidates, ~0u, ~0u);
  if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
    r.x = 1u;
    r.z = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true));
    r.w = (uint(rayQueryGetIntersectionInstanceIdEXT(q, true)) << 16u) |
          uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true));
  }
  results[pc.resultBase + i] = r;
}
