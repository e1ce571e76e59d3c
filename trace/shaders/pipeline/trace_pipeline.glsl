// ommx-trace --pipeline: the same rays, records and results as the ray-query
// shader (trace_body.glsl), traced by a ray tracing pipeline. Triangle
// candidates are the any-hit invocations, AABB candidates the intersection
// invocations; policy "confirm" accepts triangles and reports an AABB hit at
// the ray's entry into the box (clamped to tMin), "ignore" calls
// ignoreIntersectionEXT / reports nothing. The committed hit is what
// closest-hit sees (none when miss runs).
#extension GL_EXT_ray_tracing : require
#include "../trace_records.glsl"
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) buffer Results { Result results[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Candidates { Candidate candidates[]; };
layout(set = 0, binding = 4, std430) readonly buffer AabbIndex { uint aabbIndex[]; };
layout(set = 0, binding = 5, std430) readonly buffer Aabbs { float boxes[]; };
layout(push_constant) uniform P { uint rayCount; uint maxCandidates; } pc;

#ifdef OMMX_TRACE_HIT_STAGE
void recordCandidate(uint type, float t) {
  uint i = gl_LaunchIDEXT.x;
  uint count = results[i].candidateCount;
  if (count < pc.maxCandidates) {
    Candidate c;
    c.type = type;
    c.instance = uint(gl_InstanceID);
    c.geometry = uint(gl_GeometryIndexEXT);
    c.primitive = uint(gl_PrimitiveID);
    c.t = t;
    c.pad0 = c.pad1 = c.pad2 = 0u;
    candidates[i * pc.maxCandidates + count] = c;
  }
  results[i].candidateCount = count + 1u;
}
#endif
