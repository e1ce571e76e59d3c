// What the stages of the layer's ray-tracing-pipeline test share: the
// payload each ray carries (an application's own, nothing of ommx in it).
#extension GL_EXT_ray_tracing : require

struct Payload {
  uint committed;   // 1 when closest-hit ran, with the flags it saw << 1
  uint anyHits;     // any-hit invocations
  uint customIndex; // gl_InstanceCustomIndexEXT in closest-hit
  uint instancePrimitive;
};
