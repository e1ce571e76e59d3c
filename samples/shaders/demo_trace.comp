#version 460
// One ray per pixel straight down -z through the demo scene; records what
// the ray query committed. Non-opaque candidates are confirmed only where a
// procedural checkerboard "alpha" says so, to show the proceed loop at work.
#extension GL_EXT_ray_query : require
layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
struct Hit { uint kind; uint instance; uint primitive; float t; uint candidates; uint pad0, pad1, pad2; };
layout(set = 0, binding = 1, std430) buffer Hits { Hit hits[]; };
layout(push_constant) uniform P { uint width; uint height; } pc;

void main() {
  uvec2 p = gl_GlobalInvocationID.xy;
  if (p.x >= pc.width || p.y >= pc.height) return;
  vec3 origin = vec3((vec2(p) + 0.5) / vec2(pc.width, pc.height) * 4.0 - 2.0, 10.0);
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, gl_RayFlagsNoneEXT, 0xFF, origin, 0.0, vec3(0, 0, -1), 100.0);
  uint candidates = 0u;
  while (rayQueryProceedEXT(q)) {
    ++candidates;
    if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT) {
      vec2 b = rayQueryGetIntersectionBarycentricsEXT(q, false);
      if ((uint(b.x * 4.0) + uint(b.y * 4.0)) % 2u == 0u) rayQueryConfirmIntersectionEXT(q);
    } else {
      rayQueryGenerateIntersectionEXT(q, 9.0);  // the demo box's top face is at z = 1
    }
  }
  Hit h;
  h.kind = rayQueryGetIntersectionTypeEXT(q, true);
  h.instance = h.kind != 0u ? uint(rayQueryGetIntersectionInstanceIdEXT(q, true)) : ~0u;
  h.primitive = h.kind != 0u ? uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true)) : ~0u;
  h.t = h.kind != 0u ? rayQueryGetIntersectionTEXT(q, true) : -1.0;
  h.candidates = candidates;
  hits[p.y * pc.width + p.x] = h;
}
