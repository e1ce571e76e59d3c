// The body every stage of the layer's traversal tests shares: an
// application's ray query, as it would ship, with nothing of ommx in it.
// One ray straight down (-z) per origin with the pushed ray flags (0x400
// among them, given dynamically), every triangle candidate confirmed; what
// traversal committed is written out.
//
// Defines give the shapes other toolchains and frameworks produce (the
// corpus of tests/layer/corpus_test.cpp), the same answers each time:
//   TRACE_LAYOUT=std140     the buffers' layout (std430 by default)
//   TRACE_SCALAR            scalar layout; origins a uvec3 array (stride 12)
//                           of the coordinates' float bits
//   TRACE_BUFFER_REFERENCE  origins read through a buffer_reference whose
//                           address follows the flags in the push constants
//   TRACE_SMALL_TYPES       8-, 16- and 64-bit integer arithmetic
//   TRACE_SPECIALIZED       cull mask and tMax from specialization constants
//                           0 and 1, whose defaults would miss every triangle
#extension GL_EXT_ray_query : require
#ifndef TRACE_LAYOUT
#define TRACE_LAYOUT std430
#endif
#ifdef TRACE_SCALAR
#extension GL_EXT_scalar_block_layout : require
#undef TRACE_LAYOUT
#define TRACE_LAYOUT scalar
#endif
#ifdef TRACE_BUFFER_REFERENCE
#extension GL_EXT_buffer_reference : require
#endif
#ifdef TRACE_SMALL_TYPES
#extension GL_EXT_shader_explicit_arithmetic_types : require
#endif

layout(set = 0, binding = 0) uniform accelerationStructureEXT tlas;
#ifdef TRACE_SCALAR
layout(set = 0, binding = 1, scalar) readonly buffer Origins { uvec3 origins[]; };
#define ORIGIN(i) uintBitsToFloat(origins[i])
#else
layout(set = 0, binding = 1, TRACE_LAYOUT) readonly buffer Origins { vec4 origins[]; };
#define ORIGIN(i) origins[i].xyz
#endif
layout(set = 0, binding = 2, TRACE_LAYOUT) writeonly buffer Results { uvec4 results[]; };
#ifdef TRACE_BUFFER_REFERENCE
layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer OriginsRef {
  vec4 v[];
};
#undef ORIGIN
#define ORIGIN(i) pc.originsRef.v[i].xyz
#endif
layout(push_constant) uniform Push {
  uint rayFlags;
  uint resultBase;
#ifdef TRACE_BUFFER_REFERENCE
  OriginsRef originsRef;
#endif
} pc;
#ifdef TRACE_SPECIALIZED
layout(constant_id = 0) const uint kCullMask = 0u;
layout(constant_id = 1) const float kTMax = 0.5;
#else
const uint kCullMask = 0xFFu;
const float kTMax = 10.0;
#endif

void traceOne(uint i) {
  if (i >= origins.length()) return;
  rayQueryEXT q;
#ifdef TRACE_SMALL_TYPES
  const uint8_t mask = uint8_t(kCullMask);
  rayQueryInitializeEXT(q, tlas, pc.rayFlags, uint(mask), ORIGIN(i), 0.0, vec3(0.0, 0.0, -1.0),
                        kTMax);
  uint16_t candidates = uint16_t(0);
#else
  rayQueryInitializeEXT(q, tlas, pc.rayFlags, kCullMask, ORIGIN(i), 0.0, vec3(0.0, 0.0, -1.0),
                        kTMax);
  uint candidates = 0u;
#endif
  while (rayQueryProceedEXT(q)) {
    if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT) {
      ++candidates;
      rayQueryConfirmIntersectionEXT(q);
    }
  }
  uvec4 r = uvec4(0u, uint(candidates), ~0u, ~0u);
  if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
    r.x = 1u;
    r.z = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true));
#ifdef TRACE_SMALL_TYPES
    // Instance and primitive packed in 64 bits, the low word kept.
    const uint64_t packed = (uint64_t(rayQueryGetIntersectionInstanceIdEXT(q, true)) << 16ul) |
                            uint64_t(rayQueryGetIntersectionPrimitiveIndexEXT(q, true));
    r.w = uint(packed & 0xFFFFFFFFul);
#else
    r.w = (uint(rayQueryGetIntersectionInstanceIdEXT(q, true)) << 16u) |
          uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true));
#endif
  }
  results[pc.resultBase + i] = r;
}
