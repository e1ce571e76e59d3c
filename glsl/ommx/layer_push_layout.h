/* The push constants of the ommx layer's compute shaders (layer/shaders):
 * one field list per shader, from which both the C++ structures the layer
 * pushes (layer/src) and the shaders' push_constant blocks are generated, so
 * the two cannot disagree. Included by C++ and GLSL alike; docs/layer.md
 * describes the shaders.
 *
 * Each OMMX_PUSH_<SHADER>(U64, U32, U32N) lists the fields in order, as
 * U64(name) a 64-bit value (device addresses, sizes), U32(name) a 32-bit one
 * and U32N(name, n) an array of n 32-bit words. Only these three kinds are
 * used: under both C's natural alignment and std430 (push constants) a
 * scalar or a scalar array is aligned to its own size, so the two layouts
 * agree whenever the C structure has no padding, which OMMX_PUSH_STRUCT
 * checks (the explicit `pad` fields keep every list a multiple of 8 bytes).
 *
 * C++:  OMMX_PUSH_STRUCT(BuildPush, OMMX_PUSH_BUILD)  declares the structure.
 * GLSL: OMMX_PUSH_BLOCK(OMMX_PUSH_BUILD)              declares `pc`.
 */
#ifndef OMMX_LAYER_PUSH_LAYOUT_H
#define OMMX_LAYER_PUSH_LAYOUT_H

/* Bytes of the layer pipelines' push-constant range (the minimum
 * maxPushConstantsSize). */
#define OMMX_PUSH_MAX_BYTES 128u

/* build.comp: vkCmdBuildMicromapsEXT, all four passes. */
#define OMMX_PUSH_BUILD(U64, U32, U32N)                                    \
  U64(triangles)      /* VkMicromapTriangleEXT array */                    \
  U64(data)           /* packed states */                                  \
  U64(image)          /* the micromap's device image */                    \
  U64(scratch)        /* per triangle {start, size, source}, block sums */ \
  U64(trianglesAvail) /* bytes readable at `triangles` (0: no input) */    \
  U64(dataAvail)      /* bytes readable at `data` */                       \
  U64(stride)         /* triangleArrayStride */                            \
  U32(triangleCount)                                                       \
  U32(recordsStart) /* image offsets (micromap_layout.h) */                \
  U32(dataStart)                                                           \
  U32(dataBytes)                                                           \
  U32(imageSize)                                                           \
  U32(max2) /* the device's 2- and 4-state level limits */                 \
  U32(max4)                                                                \
  U32(blockCount)  /* 256-triangle blocks */                               \
  U32(dataAligned) /* data is 4-byte aligned: whole words may be read */   \
  U32(pad)

/* copy.comp pass 0: vkCmdCopyMicromapEXT (clone and compact). */
#define OMMX_PUSH_CLONE(U64, U32, U32N) \
  U64(src)                              \
  U64(dst)                              \
  U64(srcCapacity)                      \
  U64(dstCapacity)

/* copy.comp pass 1: vkCmdCopyMicromapToMemoryEXT. */
#define OMMX_PUSH_SERIALIZE(U64, U32, U32N) \
  U64(src)                                  \
  U64(dst)                                  \
  U64(srcCapacity)                          \
  U32N(version, 8) /* ommx::emulationVersionData */

/* copy.comp passes 2 and 3: vkCmdCopyMemoryToMicromapEXT. */
#define OMMX_PUSH_DESERIALIZE(U64, U32, U32N)               \
  U64(src)                                                  \
  U64(dst)                                                  \
  U64(srcAvail) /* bytes readable at `src` (0: no input) */ \
  U64(dstCapacity)                                          \
  U32N(version, 8) /* ommx::emulationVersionData */         \
  U32(max2)                                                 \
  U32(max4)                                                 \
  U32(maxTriangles)                                         \
  U32(pad)

/* query.comp pass 0: vkCmdWriteMicromapsPropertiesEXT, one query. */
#define OMMX_PUSH_QUERY_WRITE(U64, U32, U32N)                                         \
  U64(micromap)                                                                       \
  U64(slot)          /* the query's 16 bytes in the emulated pool */                  \
  U64(capacity)      /* the micromap's size */                                        \
  U32(serialization) /* 1: MICROMAP_SERIALIZATION_SIZE, 0: MICROMAP_COMPACTED_SIZE */ \
  U32(pad)

/* query.comp pass 1: vkCmdCopyQueryPoolResults of an emulated pool. */
#define OMMX_PUSH_QUERY_COPY(U64, U32, U32N) \
  U64(pool)                                  \
  U64(dst)                                   \
  U64(stride)                                \
  U32(first)                                 \
  U32(count)                                 \
  U32(flags) /* VkQueryResultFlags */        \
  U32(pad)

/* acceleration.comp pass 0: a BLAS geometry's micromap indices copied to
 * one u32 per primitive. */
#define OMMX_PUSH_INDEX_COPY(U64, U32, U32N)                \
  U64(src)    /* the first index */                         \
  U64(dst)    /* u32 per primitive */                       \
  U64(stride) /* bytes between indices */                   \
  U32(count)  /* indices inside the application's buffer */ \
  U32(size)   /* bytes per index: 1, 2 or 4 */

/* acceleration.comp pass 1: a TLAS build's instances prepared for the
 * driver. */
#define OMMX_PUSH_INSTANCE_PREP(U64, U32, U32N)                         \
  U64(src)             /* instances, or pointers to them */             \
  U64(driverInstances) /* 64 bytes each, what the driver builds from */ \
  U64(records)         /* OMMX_REG_INSTANCE_BYTES each */               \
  U64(registry)                                                         \
  U32(count) /* the build's primitiveCount */                           \
  U32(arrayOfPointers)                                                  \
  U32(slot)                                                             \
  U32(available) /* instances of an array inside the application's buffer */

#ifdef __cplusplus
#include <cstdint>

#define OMMX_PUSH_CXX_U64(name) uint64_t name;
#define OMMX_PUSH_CXX_U32(name) uint32_t name;
#define OMMX_PUSH_CXX_U32N(name, n) uint32_t name[n];
#define OMMX_PUSH_BYTES_U64(name) +8u
#define OMMX_PUSH_BYTES_U32(name) +4u
#define OMMX_PUSH_BYTES_U32N(name, n) +4u * (n)
/* The structure of a field list, checked to have no padding (so that its
 * offsets are the std430 ones) and to fit the push-constant range. */
#define OMMX_PUSH_STRUCT(Name, LIST)                                                             \
  struct Name {                                                                                  \
    LIST(OMMX_PUSH_CXX_U64, OMMX_PUSH_CXX_U32, OMMX_PUSH_CXX_U32N)                               \
  };                                                                                             \
  static_assert(                                                                                 \
      sizeof(Name) == (0u LIST(OMMX_PUSH_BYTES_U64, OMMX_PUSH_BYTES_U32, OMMX_PUSH_BYTES_U32N)), \
      #Name ": the field list has padding, so C++ and std430 offsets differ");                   \
  static_assert(sizeof(Name) <= OMMX_PUSH_MAX_BYTES, #Name ": larger than the push range")
#else
#define OMMX_PUSH_GLSL_U64(name) uint64_t name;
#define OMMX_PUSH_GLSL_U32(name) uint name;
#define OMMX_PUSH_GLSL_U32N(name, n) uint name[n];
#define OMMX_PUSH_BLOCK(LIST) \
  layout(push_constant)       \
      uniform Push{LIST(OMMX_PUSH_GLSL_U64, OMMX_PUSH_GLSL_U32, OMMX_PUSH_GLSL_U32N)} pc
#endif

#endif /* OMMX_LAYER_PUSH_LAYOUT_H */
