/* The layout of the ommx table buffer: the one storage buffer through which
 * the runtime (C++) tells lowered shaders (GLSL) about instances, geometries
 * and micromaps. This file is the single definition: it is included by
 * runtime/src/scene_tables.cpp and by glsl/ommx/tables.glsl, so it may use
 * nothing but #define of integer constants. docs/table-layout.md explains it.
 *
 * The buffer is an array of 32-bit words. All offsets are in words from the
 * start of the buffer unless named *_BYTE_*.
 *
 *   header          OMMX_HEADER_WORDS words
 *   instances       OMMX_INSTANCE_WORDS per TLAS instance, in instance order
 *   geometries      OMMX_GEOMETRY_WORDS per geometry of every BLAS
 *   micromaps       per micromap: OMMX_TRIANGLE_WORDS per triangle record
 *   index data      each geometry's micromap indices, as the application gave them
 *   state data      each micromap's packed states (bytes, LSB first)
 */
#ifndef OMMX_TABLE_LAYOUT_H
#define OMMX_TABLE_LAYOUT_H

#define OMMX_TABLE_MAGIC 0x584D4D4Fu /* "OMMX" */
#define OMMX_TABLE_VERSION 2u

/* Header */
#define OMMX_HEADER_WORDS 8u
#define OMMX_HEADER_MAGIC 0u
#define OMMX_HEADER_VERSION 1u
#define OMMX_HEADER_INSTANCE_COUNT 2u
#define OMMX_HEADER_INSTANCES_OFFSET 3u
#define OMMX_HEADER_GEOMETRY_COUNT 4u
#define OMMX_HEADER_TOTAL_WORDS 5u
#define OMMX_HEADER_FLAGS 6u
/* Set when some driver geometry is opaque only because its micromap says so
 * (EmulatedBlasOptions::partitionOpaqueTriangles): a ray query for which
 * micromaps do not apply must then have the driver return every candidate
 * (NoOpaque), and classifies each from the geometry records. */
#define OMMX_HEADER_OPAQUE_BY_MICROMAP 0x1u

/* Instance record, indexed by rayQueryGetIntersectionInstanceIdEXT. */
#define OMMX_INSTANCE_WORDS 4u
#define OMMX_INSTANCE_FLAGS 0u      /* the application's VkGeometryInstanceFlagsKHR (low 8 bits) */
#define OMMX_INSTANCE_GEOMETRIES 1u /* word offset of its BLAS's first geometry record */
#define OMMX_INSTANCE_GEOMETRY_COUNT 2u /* geometries in its BLAS (bounds every lookup) */
/* Set in OMMX_INSTANCE_FLAGS when the instance's BLAS has micromap geometry
 * (or the runtime changed the flags the driver sees): its candidates need the
 * geometry record. Without it, the driver's own view of opacity is exact. */
#define OMMX_INSTANCE_NEEDS_LOOKUP 0x100u
/* Set when the BLAS has partitioned micromap geometry (EmulatedBlasOptions::
 * partitionOpaqueTriangles): the driver's geometry and primitive indices of
 * its hits are mapped back to the application's. */
#define OMMX_INSTANCE_REMAPS 0x200u

/* Geometry record, indexed by the driver's geometry index
 * (rayQueryGetIntersectionGeometryIndexEXT before remapping). */
#define OMMX_GEOMETRY_WORDS 7u
#define OMMX_GEOMETRY_FLAGS 0u
#define OMMX_GEOMETRY_INDEX_DATA 1u      /* byte offset of the index data (INDEX_TYPE != NONE) */
#define OMMX_GEOMETRY_BASE_TRIANGLE 2u   /* baseTriangle */
#define OMMX_GEOMETRY_MICROMAP 3u        /* word offset of the micromap's triangle records */
#define OMMX_GEOMETRY_PRIMITIVE_COUNT 4u /* primitives (bounds the index read) */
#define OMMX_GEOMETRY_APP_GEOMETRY 5u    /* the application's geometry index */
/* Partitions: word offset of the primitive map, its length (the driver
 * geometry's primitive count) followed by the application primitive of each
 * driver primitive. PRIMITIVE_COUNT, the micromap fields and APP_GEOMETRY
 * are the application geometry's. */
#define OMMX_GEOMETRY_PRIMITIVE_MAP 6u

#define OMMX_GEOMETRY_OPAQUE 0x1u       /* the application's VK_GEOMETRY_OPAQUE_BIT_KHR */
#define OMMX_GEOMETRY_HAS_MICROMAP 0x2u /* an opacity micromap binding is attached */
#define OMMX_GEOMETRY_IS_AABBS 0x4u
#define OMMX_GEOMETRY_IS_PARTITION \
  0x8u /* driver geometry holding some of an application geometry's triangles */
#define OMMX_GEOMETRY_INDEX_SHIFT 4u /* bits 4..5: index type code */
#define OMMX_GEOMETRY_INDEX_MASK 0x30u
#define OMMX_INDEX_CODE_NONE 0u
#define OMMX_INDEX_CODE_UINT8 1u
#define OMMX_INDEX_CODE_UINT16 2u
#define OMMX_INDEX_CODE_UINT32 3u

/* Micromap triangle record (VkMicromapTriangleKHR, re-based). */
#define OMMX_TRIANGLE_WORDS 2u
#define OMMX_TRIANGLE_DATA_BYTE_OFFSET 0u /* byte offset of its states in the buffer */
#define OMMX_TRIANGLE_LEVEL_FORMAT 1u     /* subdivisionLevel | format << 16 */

/* Where lowered shaders find the buffer unless told otherwise: see
 * docs/table-layout.md ("Binding"). */
#define OMMX_DEFAULT_BINDING 0

#endif /* OMMX_TABLE_LAYOUT_H */
