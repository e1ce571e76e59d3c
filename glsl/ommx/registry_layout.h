/* The ommx layer's registry: how a shader the layer lowered finds the
 * micromaps of a candidate without any descriptor of the application's
 * being touched. One registry per VkDevice, a buffer whose device address
 * is baked into every module the layer lowers. This file is the single
 * definition, included by the layer (layer/src, layer/shaders) and by the
 * lowered lookup (glsl/ommx/registry.glsl), so it may use nothing but
 * #define of integer constants. docs/layer.md explains it.
 *
 * All offsets are in bytes; all fields are little-endian; 64-bit fields are
 * device addresses, 8-aligned.
 *
 * The chain a lookup follows, every step bounded by the count the previous
 * one gives (so that undefined inputs read inside the layer's buffers only):
 *
 *   driver instance custom index  = slot (the layer wrote it into the TLAS)
 *   registry slot[slot]           -> the TLAS's instance records, count
 *   instance record[instanceId]   -> the application's custom index and
 *                                    flags, the BLAS entry address
 *   BLAS entry                    -> geometry records, count
 *   geometry record[geometryIndex]-> flags, baseTriangle, index copy,
 *                                    micromap device image (micromap_layout.h)
 *
 * Registry:
 *   header        OMMX_REG_HEADER_BYTES
 *   slots         OMMX_REG_SLOT_BYTES each, SLOT_CAPACITY of them. Slot 0 is
 *                 never given to a TLAS: a custom index of 0 (an instance the
 *                 layer did not prepare) finds no records.
 *   BLAS entries  OMMX_REG_BLAS_BYTES each, BLAS_CAPACITY (a power of two) of
 *                 them: an open-addressed hash table keyed by the BLAS's
 *                 device address, probed linearly from
 *                 OMMX_REG_BLAS_HASH(address) & (capacity - 1) for at most
 *                 MAX_PROBE entries. Only the TLAS prep shader searches it;
 *                 an entry's address is the BLAS's record address.
 */
#ifndef OMMX_REGISTRY_LAYOUT_H
#define OMMX_REGISTRY_LAYOUT_H

#define OMMX_REG_MAGIC 0x4752584Fu /* "OXRG" */
#define OMMX_REG_VERSION 1u

/* Header words */
#define OMMX_REG_HEADER_BYTES 32u
#define OMMX_REG_W_MAGIC 0u
#define OMMX_REG_W_VERSION 1u
#define OMMX_REG_W_SLOT_CAPACITY 2u
#define OMMX_REG_W_BLAS_CAPACITY 3u
#define OMMX_REG_W_SLOTS_OFFSET 4u /* bytes from the registry start */
#define OMMX_REG_W_BLAS_OFFSET 5u  /* bytes from the registry start */
#define OMMX_REG_W_MAX_PROBE 6u    /* longest probe sequence the host has made */

/* Slot: written by the TLAS prep dispatch, on the GPU timeline, each time
 * the TLAS is built. */
#define OMMX_REG_SLOT_BYTES 16u
#define OMMX_REG_S_INSTANCES 0u      /* u64: address of the instance records */
#define OMMX_REG_S_INSTANCE_COUNT 8u /* u32 */

/* Instance record, indexed by the driver's instance id (InstanceId). */
#define OMMX_REG_INSTANCE_BYTES 16u
/* u32: the application's instanceCustomIndex | its instance flags << 24,
 * the packing of VkAccelerationStructureInstanceKHR's second word. */
#define OMMX_REG_I_CUSTOM_INDEX_FLAGS 0u
#define OMMX_REG_I_LAYER_FLAGS 4u /* u32: OMMX_REG_INSTANCE_* */
#define OMMX_REG_I_BLAS 8u        /* u64: BLAS entry address, 0 if none */
/* The BLAS has micromap geometry: its candidates need the geometry record
 * (the driver saw it non-opaque and without the instance's FORCE_OPAQUE). */
#define OMMX_REG_INSTANCE_HAS_MICROMAPS 0x1u

/* BLAS entry: the key is written by the host when the BLAS is created and
 * cleared when it is destroyed; the rest by each build, on the GPU timeline. */
#define OMMX_REG_BLAS_BYTES 32u
#define OMMX_REG_B_KEY 0u             /* u64: BLAS device address */
#define OMMX_REG_B_GEOMETRIES 8u      /* u64: address of the geometry records */
#define OMMX_REG_B_GEOMETRY_COUNT 16u /* u32 */
#define OMMX_REG_B_FLAGS 20u          /* u32: OMMX_REG_BLAS_* */
#define OMMX_REG_KEY_EMPTY 0u
#define OMMX_REG_KEY_DELETED 1u /* no BLAS address is odd (they are 256-aligned) */
#define OMMX_REG_BLAS_HAS_MICROMAPS 0x1u
/* The hash of a BLAS address's two words (lo, hi): addresses are 256-aligned. */
#define OMMX_REG_BLAS_HASH(lo, hi) ((((lo) >> 8u) ^ ((hi)*0x9E3779B1u)) * 0x85EBCA6Bu)

/* Geometry record, indexed by the geometry index. */
#define OMMX_REG_GEOMETRY_BYTES 32u
/* u32: OMMX_GEOMETRY_OPAQUE | OMMX_GEOMETRY_HAS_MICROMAP | OMMX_GEOMETRY_IS_AABBS
 * and the index type code in OMMX_GEOMETRY_INDEX_MASK (ommx/table_layout.h). */
#define OMMX_REG_G_FLAGS 0u
#define OMMX_REG_G_BASE_TRIANGLE 4u   /* u32: baseTriangle */
#define OMMX_REG_G_PRIMITIVE_COUNT 8u /* u32: primitives with a micromap index */
#define OMMX_REG_G_MICROMAP 16u       /* u64: the micromap's device image, 0 for none */
/* u64: the layer's copy of the application's micromap indices, one u32 a
 * primitive holding the raw value (zero-extended: the index type code says
 * which patterns are special indices); 0 when the index type is NONE. */
#define OMMX_REG_G_INDICES 24u

/* Capacities unless OMMX_LAYER_MAX_TLAS / OMMX_LAYER_MAX_BLAS say otherwise. */
#define OMMX_REG_DEFAULT_SLOTS 16384u
#define OMMX_REG_DEFAULT_BLAS 65536u
/* A slot must fit the instance custom index (24 bits). */
#define OMMX_REG_MAX_SLOTS 0xFFFFFFu

#endif /* OMMX_REGISTRY_LAYOUT_H */
