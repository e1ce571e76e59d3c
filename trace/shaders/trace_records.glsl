// What ommx-trace's shaders exchange with the host, per ray: the ray, every
// candidate traversal presented, the committed hit. The host's mirror is
// trace/include/ommx/trace/trace_io.h (GpuRay, GpuCandidate, GpuResult).
// Shared by the ray-query shader (trace_body.glsl) and the pipeline's stages
// (pipeline/trace_pipeline.glsl).
#ifndef OMMX_TRACE_RECORDS_GLSL
#define OMMX_TRACE_RECORDS_GLSL
struct Ray {
  vec4 originTMin;
  vec4 directionTMax;
  uint cullMask;
  uint flags;
  uint confirm;
  uint pad;
};
struct Candidate {
  uint type;  // 1 triangle, 2 AABB
  uint instance;
  uint geometry;
  uint primitive;
  float t;
  uint pad0, pad1, pad2;
};
struct Result {
  uint candidateCount;  // zeroed by the host
  uint type;  // 0 none, 1 triangle, 2 AABB
  uint instance;
  uint geometry;
  uint primitive;
  float t;
  float u;
  float v;
};
#endif
