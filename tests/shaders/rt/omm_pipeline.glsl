// The pipeline case shape's shared declarations (tests/omm_pipeline_harness.h):
// one record per ray, written by whichever stages run for it.
#extension GL_EXT_ray_tracing : require
struct OmmPipelineRay {
  float u, v, z;
  uint flags;
};
layout(set = 0, binding = 1, std430) readonly buffer Rays { OmmPipelineRay rays[]; };
// 0 outcome (0 miss, 2 closest-hit, sentinel when neither ran), 1 any-hit
// calls, 2 flags any-hit saw, 3 flags closest-hit/miss saw, 4 intersection
// calls, 5 flags intersection saw, 6 custom index | instance << 16,
// 7 primitive | geometry << 16, 8-9 attributes, 10 hit kind, 11 payload back,
layout(set = 0, binding = 2, std430) buffer Records { uint records[]; };
layout(push_constant) uniform Push {
  uint count;
  uint anyHitPolicy;  // 0 accept, 1 ignoreIntersectionEXT, 2 terminateRayEXT
  uint secondFlags;   // OMM_RECURSE: closest-hit traces the same ray again with these
} push;
// 12 flags the second ray's closest-hit or miss saw (OMM_RECURSE)
#define OMM_RECORD_WORDS 13u
// The payload while the second ray (traced from closest-hit) is in flight.
#define OMM_SECOND_RAY 100u
uint ommRecord() { return gl_LaunchIDEXT.x * OMM_RECORD_WORDS; }
