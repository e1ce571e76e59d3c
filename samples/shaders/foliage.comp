#version 460
// ommx-demo's renderer: alpha-tested foliage cards in front of a backdrop,
// primary visibility plus one shadow ray toward the light. Written against
// GL_EXT_opacity_micromap, as an application for the native extension would
// be; ommx lowers it. The proceed loops alpha-test every card candidate that
// reaches them: with micromaps only the unknown micro-triangles do, without
// micromaps every card hit does, with opaque cards none does.
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(set = 0, binding = 1, std430) readonly buffer CardUvs { vec2 cardUvs[]; };  // 3 per card triangle
layout(set = 0, binding = 2, std430) readonly buffer Alpha { float alphaTexels[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Image { uint pixels[]; };
layout(set = 0, binding = 4, std430) writeonly buffer Stats { uvec4 stats[]; };  // candidates, alpha fetches, rays
layout(set = 0, binding = 5) uniform sampler2D alphaTexture;  // the same texels, bilinear, clamp
// How the alpha test reads alpha: false, texels from a buffer filtered here;
// true, a texture sampled through a sampler, as renderers do.
layout(constant_id = 0) const bool kSampleTexture = false;
layout(push_constant) uniform Params {
  vec4 eye;      // xyz
  vec4 forward;  // xyz, w: tan(fov/2)
  vec4 right;
  vec4 up;
  vec4 light;    // xyz: direction toward the light
  uint width;
  uint height;
  uint extraRayFlags;  // gl_RayFlagsForceOpacityMicromap2StateEXT for the 2-state variant
  uint alphaSize;
} pc;

const uint CARDS = 1u;  // instance custom index of the card instances

uint candidates = 0u, fetches = 0u, rays = 0u;

#include "foliage_alpha.glsl"

// The candidate's alpha, through the sampler or filtered from the buffer.
float alphaAt(vec2 uv) {
  ++fetches;
  if (kSampleTexture) return textureLod(alphaTexture, uv, 0.0).r;
  return filteredAlpha(uv);
}

// The alpha test of the candidate triangle, as every alpha-tested renderer does it.
bool candidatePasses(rayQueryEXT q) {
  uint prim = uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false));
  vec2 b = rayQueryGetIntersectionBarycentricsEXT(q, false);
  vec2 uv = cardUvs[3u * prim] * (1.0 - b.x - b.y) + cardUvs[3u * prim + 1u] * b.x + cardUvs[3u * prim + 2u] * b.y;
  return alphaAt(uv) > 0.5;
}

void traceRay(rayQueryEXT q, vec3 origin, vec3 dir, uint flags) {
  ++rays;
  rayQueryInitializeEXT(q, scene, flags | pc.extraRayFlags, 0xFF, origin, 1e-3, dir, 1e4);
  while (rayQueryProceedEXT(q)) {
    ++candidates;
    if (rayQueryGetIntersectionInstanceCustomIndexEXT(q, false) == int(CARDS) && candidatePasses(q))
      rayQueryConfirmIntersectionEXT(q);
  }
}

vec3 cardColour(uint prim, vec2 b) {
  float h = fract(float(prim / 2u) * 0.618034);
  return mix(vec3(0.16, 0.42, 0.10), vec3(0.45, 0.62, 0.16), h) * (0.8 + 0.4 * b.y);
}

void main() {
  uvec2 p = gl_GlobalInvocationID.xy;
  if (p.x >= pc.width || p.y >= pc.height) return;
  vec2 ndc = (vec2(p) + 0.5) / vec2(pc.width, pc.height) * 2.0 - 1.0;
  float aspect = float(pc.width) / float(pc.height);
  vec3 dir = normalize(pc.forward.xyz + pc.forward.w * (ndc.x * aspect * pc.right.xyz - ndc.y * pc.up.xyz));

  rayQueryEXT primary;
  traceRay(primary, pc.eye.xyz, dir, gl_RayFlagsNoneEXT);
  vec3 colour = mix(vec3(0.55, 0.70, 0.95), vec3(0.25, 0.45, 0.85), clamp(dir.y * 2.0, 0.0, 1.0));  // sky
  if (rayQueryGetIntersectionTypeEXT(primary, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
    float t = rayQueryGetIntersectionTEXT(primary, true);
    vec3 hit = pc.eye.xyz + t * dir;
    int kind = rayQueryGetIntersectionInstanceCustomIndexEXT(primary, true);
    uint prim = uint(rayQueryGetIntersectionPrimitiveIndexEXT(primary, true));
    vec2 b = rayQueryGetIntersectionBarycentricsEXT(primary, true);
    vec3 albedo = kind == int(CARDS) ? cardColour(prim, b)
                                    : (hit.y < 0.01 ? vec3(0.45, 0.38, 0.28) : vec3(0.62, 0.60, 0.56));
    // Shadow ray: any opaque hit toward the light ends it.
    rayQueryEXT shadow;
    traceRay(shadow, hit, normalize(pc.light.xyz), gl_RayFlagsTerminateOnFirstHitEXT);
    bool lit = rayQueryGetIntersectionTypeEXT(shadow, true) == gl_RayQueryCommittedIntersectionNoneEXT;
    colour = albedo * (lit ? 1.0 : 0.38);
  }
  uvec3 c = uvec3(clamp(colour, 0.0, 1.0) * 255.0 + 0.5);
  uint index = p.y * pc.width + p.x;
  pixels[index] = c.r | c.g << 8 | c.b << 16 | 0xFF000000u;
  stats[index] = uvec4(candidates, fetches, rays, 0u);
}
