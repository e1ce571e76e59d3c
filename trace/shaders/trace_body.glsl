// The body of ommx-trace's default shader (trace_ext.comp, trace_khr.comp):
// one ray query per ray; records every candidate rayQueryProceedEXT returns
// and the committed hit. Policy "confirm" confirms each triangle candidate
// and generates each AABB hit at the ray's entry into the box (clamped to
// tMin); "ignore" confirms nothing.
layout(local_size_x = 64) in;

layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
#include "trace_records.glsl"
layout(set = 0, binding = 1, std430) readonly buffer Rays { Ray rays[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { Result results[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Candidates { Candidate candidates[]; };
// aabbIndex[instance] = where that instance's per-geometry first-box indices
// start (in aabbIndex); boxes are 6 floats each.
layout(set = 0, binding = 4, std430) readonly buffer AabbIndex { uint aabbIndex[]; };
layout(set = 0, binding = 5, std430) readonly buffer Aabbs { float boxes[]; };
layout(push_constant) uniform P { uint rayCount; uint maxCandidates; } pc;

float aabbEntry(rayQueryEXT q, float tMin) {
  uint instance = uint(rayQueryGetIntersectionInstanceIdEXT(q, false));
  uint geometry = uint(rayQueryGetIntersectionGeometryIndexEXT(q, false));
  uint box = aabbIndex[aabbIndex[instance] + geometry] + uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false));
  vec3 o = rayQueryGetIntersectionObjectRayOriginEXT(q, false);
  vec3 d = rayQueryGetIntersectionObjectRayDirectionEXT(q, false);
  vec3 lo = vec3(boxes[6 * box], boxes[6 * box + 1], boxes[6 * box + 2]);
  vec3 hi = vec3(boxes[6 * box + 3], boxes[6 * box + 4], boxes[6 * box + 5]);
  float entry = tMin;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) continue;
    float ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    entry = max(entry, min(ta, tb));
  }
  return entry;
}

void main() {
  // Large ray counts are dispatched as rows of gl_NumWorkGroups.x groups.
  uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  if (i >= pc.rayCount) return;
  Ray r = rays[i];
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, r.flags, r.cullMask, r.originTMin.xyz, r.originTMin.w, r.directionTMax.xyz,
                        r.directionTMax.w);
  uint count = 0u;
#ifdef OMMX_TRACE_PROCEED_AS_VALUE
  // The proceed as a value rather than the loop's condition (the pass then
  // filters in a loop of its own): tests/gpu_scene_test.cpp runs both.
  for (;;) {
    bool more = rayQueryProceedEXT(q);
    if (!more) break;
#else
  while (rayQueryProceedEXT(q)) {
#endif
    bool triangle = rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT;
    float t = triangle ? rayQueryGetIntersectionTEXT(q, false) : aabbEntry(q, r.originTMin.w);
    if (count < pc.maxCandidates) {
      Candidate c;
      c.type = triangle ? 1u : 2u;
      c.instance = uint(rayQueryGetIntersectionInstanceIdEXT(q, false));
      c.geometry = uint(rayQueryGetIntersectionGeometryIndexEXT(q, false));
      c.primitive = uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, false));
      c.t = t;
      c.pad0 = c.pad1 = c.pad2 = 0u;
      candidates[i * pc.maxCandidates + count] = c;
    }
    ++count;
    if (r.confirm == 0u) continue;
    if (triangle) {
      rayQueryConfirmIntersectionEXT(q);
    } else {
      bool committed = rayQueryGetIntersectionTypeEXT(q, true) != gl_RayQueryCommittedIntersectionNoneEXT;
      float limit = committed ? rayQueryGetIntersectionTEXT(q, true) : r.directionTMax.w;
      if (t <= limit) rayQueryGenerateIntersectionEXT(q, t);
    }
  }
  Result res;
  res.candidateCount = count;
  res.type = rayQueryGetIntersectionTypeEXT(q, true);
  bool hit = res.type != gl_RayQueryCommittedIntersectionNoneEXT;
  res.instance = hit ? uint(rayQueryGetIntersectionInstanceIdEXT(q, true)) : 0u;
  res.geometry = hit ? uint(rayQueryGetIntersectionGeometryIndexEXT(q, true)) : 0u;
  res.primitive = hit ? uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true)) : 0u;
  res.t = hit ? rayQueryGetIntersectionTEXT(q, true) : 0.0;
  vec2 b = res.type == gl_RayQueryCommittedIntersectionTriangleEXT ? rayQueryGetIntersectionBarycentricsEXT(q, true)
                                                                    : vec2(0.0);
  res.u = b.x;
  res.v = b.y;
  results[i] = res;
}
