/* The device image of one micromap: the bytes the ommx layer writes into a
 * VkMicromapEXT's storage (its buffer range) when it builds, copies or
 * deserializes it, and that lowered shaders read through the micromap's
 * device address. This file is the single definition, included by the host
 * builder (core/src/micromap.cpp: micromapImageLayout, micromapImageHeader,
 * Micromap::deviceImage; the layer writes its headers with them), the layer's
 * compute shaders (layer/shaders) and, later, the lowered lookup; so it may
 * use nothing but #define of integer constants and of the expressions
 * below. docs/layer.md explains it.
 *
 * All fields are little-endian 32-bit words; offsets are in bytes from the
 * start of the image (the micromap's device address, 256-byte aligned).
 *
 *   header      OMMX_MM_HEADER_BYTES
 *   usage       OMMX_MM_USAGE_BYTES per VkMicromapUsageEXT bin, as the build gave them
 *   (pad to 8)
 *   records     OMMX_MM_RECORD_BYTES per triangle, in triangle order
 *   data        the triangles' states, densely packed in triangle order
 *   (pad to 8)  zero
 *
 * Invariant (what makes a lookup safe without bounds checks beyond
 * triangle < TRIANGLE_COUNT): every record either has format
 * OMMX_MM_FORMAT_NONE or names a 2-/4-state format, a level within the
 * device's limits and a data region inside [DATA_OFFSET, DATA_OFFSET +
 * DATA_SIZE). A record of format NONE is a triangle whose build input was
 * undefined (see docs/layer.md); it has no states.
 */
#ifndef OMMX_MICROMAP_LAYOUT_H
#define OMMX_MICROMAP_LAYOUT_H

#include "ommx/constants.h"

#define OMMX_MM_MAGIC 0x444D584Fu /* "OXMD" */
#define OMMX_MM_VERSION 1u

/* Header words */
#define OMMX_MM_HEADER_BYTES 48u
#define OMMX_MM_HEADER_WORDS 12u
#define OMMX_MM_W_MAGIC 0u
#define OMMX_MM_W_VERSION 1u
#define OMMX_MM_W_FLAGS 2u
#define OMMX_MM_W_TRIANGLE_COUNT 3u
#define OMMX_MM_W_RECORDS_OFFSET 4u     /* bytes from the image start */
#define OMMX_MM_W_DATA_OFFSET 5u        /* bytes from the image start, 8-aligned */
#define OMMX_MM_W_DATA_SIZE 6u          /* packed state bytes (no padding) */
#define OMMX_MM_W_USAGE_COUNT 7u        /* histogram bins that follow the header */
#define OMMX_MM_W_IMAGE_SIZE 8u         /* whole image, padding included: the compacted size */
#define OMMX_MM_W_SERIALIZED_SIZE_LO 9u /* vkCmdCopyMicromapToMemoryEXT bytes */
#define OMMX_MM_W_SERIALIZED_SIZE_HI 10u
#define OMMX_MM_W_RESERVED 11u

/* Where the parts lie, from the histogram's bin count, the triangle count
 * and the packed state bytes; arguments are 64-bit (uint64_t in C and GLSL),
 * so that no sum wraps. Header word RECORDS_OFFSET is
 * OMMX_MM_RECORDS_OFFSET(usageCount), DATA_OFFSET is
 * OMMX_MM_DATA_OFFSET(records, triangles), IMAGE_SIZE is
 * OMMX_MM_IMAGE_SIZE(data, dataBytes) and the serialized size is
 * OMMX_MM_SERIALIZED_SIZE(usageCount, triangles, dataBytes). An image with
 * no bins and no triangles (the INVALID one) is the header alone. */
#define OMMX_MM_ALIGN8(v) (((v) + 7u) / 8u * 8u)
#define OMMX_MM_RECORDS_OFFSET(usageCount) \
  OMMX_MM_ALIGN8(OMMX_MM_HEADER_BYTES + (usageCount)*OMMX_MM_USAGE_BYTES)
#define OMMX_MM_DATA_OFFSET(records, triangles) ((records) + (triangles)*OMMX_MM_RECORD_BYTES)
#define OMMX_MM_IMAGE_SIZE(data, dataBytes) OMMX_MM_ALIGN8((data) + (dataBytes))
#define OMMX_MM_SERIALIZED_SIZE(usageCount, triangles, dataBytes)   \
  (OMMX_MM_SERIAL_HEADER_BYTES + (usageCount)*OMMX_MM_USAGE_BYTES + \
   (triangles)*OMMX_MM_RECORD_BYTES + (dataBytes))

/* OMMX_MM_W_FLAGS: the build (or deserialization) had inputs the layer
 * refuses as a whole (unknown histogram format or level, too many triangles,
 * storage too small, incompatible serialized data); the image is then only
 * this header, with no triangles. */
#define OMMX_MM_FLAG_INVALID 0x1u

/* Usage bin: VkMicromapUsageEXT {count, subdivisionLevel, format}. */
#define OMMX_MM_USAGE_BYTES 12u

/* Triangle record: VkMicromapTriangleEXT with dataOffset re-based to the
 * image start. Word 0: dataOffset; word 1: subdivisionLevel | format << 16. */
#define OMMX_MM_RECORD_BYTES 8u
#define OMMX_MM_R_DATA_OFFSET 0u
#define OMMX_MM_R_LEVEL_FORMAT 1u
#define OMMX_MM_FORMAT_NONE 0u
/* The two formats are the extension's own values (ommx/constants.h). */
#define OMMX_MM_FORMAT_2_STATE OMMX_FORMAT_2_STATE
#define OMMX_MM_FORMAT_4_STATE OMMX_FORMAT_4_STATE

/* Serialized form (vkCmdCopyMicromapToMemoryEXT, ommx::Micromap::serialize):
 * 32 version bytes, u64 serializedSize, u64 deserializedSize, then the words
 * below, the usage bins, the records (dataOffset relative to the data) and
 * the data. */
#define OMMX_MM_SERIAL_MAGIC 0x4D584D4Fu /* "OMXM" */
#define OMMX_MM_SERIAL_VERSION 1u
#define OMMX_MM_SERIAL_HEADER_BYTES 72u
#define OMMX_MM_SERIAL_W_SERIALIZED_SIZE 8u /* word index of the u64 */
#define OMMX_MM_SERIAL_W_DESERIALIZED_SIZE 10u
#define OMMX_MM_SERIAL_W_MAGIC 12u
#define OMMX_MM_SERIAL_W_VERSION 13u
#define OMMX_MM_SERIAL_W_FLAGS 14u
#define OMMX_MM_SERIAL_W_USAGE_COUNT 15u
#define OMMX_MM_SERIAL_W_TRIANGLE_COUNT 16u
#define OMMX_MM_SERIAL_W_DATA_SIZE 17u

#endif /* OMMX_MICROMAP_LAYOUT_H */
