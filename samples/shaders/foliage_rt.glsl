// ommx-demo --pipeline: the foliage renderer of foliage.comp as a ray
// tracing pipeline. The alpha test lives in the any-hit shader, as
// renderers write it; with micromaps (lowered by ommx) it runs only for
// unknown micro-triangles. Same scene, camera, shading and counters.
#extension GL_EXT_ray_tracing : require
layout(set = 0, binding = 1, std430) readonly buffer CardUvs { vec2 cardUvs[]; };  // 3 per card triangle
layout(set = 0, binding = 2, std430) readonly buffer Alpha { float alphaTexels[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Image { uint pixels[]; };
layout(set = 0, binding = 4, std430) writeonly buffer Stats { uvec4 stats[]; };  // candidates, alpha fetches, rays
layout(push_constant) uniform Params {
  vec4 eye;
  vec4 forward;  // w: tan(fov/2)
  vec4 right;
  vec4 up;
  vec4 light;
  uint width;
  uint height;
  uint extraRayFlags;
  uint alphaSize;
} pc;

const uint CARDS = 1u;  // instance custom index of the card instances

struct Payload {
  float t;  // < 0: nothing committed
  uint kind;
  uint prim;
  vec2 bary;
  uint candidates;  // any-hit invocations of the application's code
  uint fetches;
};
