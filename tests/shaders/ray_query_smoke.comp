#version 460
// One ray per input; confirms every triangle candidate and reports the
// committed hit, so the test can compare with the scene's geometry.
#extension GL_EXT_ray_query : require
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
struct Ray { vec4 origin; vec4 direction; uint flags; uint pad0, pad1, pad2; };
struct Hit { uint kind; uint instance; uint primitive; uint candidates; float t; float u; float v; uint pad; };
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Hits { Hit hits[]; };
layout(push_constant) uniform P { uint count; } pc;

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= pc.count) return;
  Ray r = rays[i];
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, r.flags, 0xFF, r.origin.xyz, 0.0, r.direction.xyz, 100.0);
  uint candidates = 0u;
  while (rayQueryProceedEXT(q)) {
    ++candidates;
    rayQueryConfirmIntersectionEXT(q);
  }
  Hit h;
  h.kind = rayQueryGetIntersectionTypeEXT(q, true);
  h.instance = h.kind != 0u ? uint(rayQueryGetIntersectionInstanceIdEXT(q, true)) : ~0u;
  h.primitive = h.kind != 0u ? uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true)) : ~0u;
  h.candidates = candidates;
  h.t = h.kind != 0u ? rayQueryGetIntersectionTEXT(q, true) : -1.0;
  vec2 b = h.kind != 0u ? rayQueryGetIntersectionBarycentricsEXT(q, true) : vec2(-1.0);
  h.u = b.x;
  h.v = b.y;
  hits[i] = h;
}
