/* The shader ABI of opacity micromaps: every value of VK_EXT/KHR_opacity_micromap
 * and of SPIR-V that ommx's C++ core, its GLSL module and its SPIR-V pass use.
 * This file is the single definition. It is included by C++
 * (core/include/ommx/core/vk_khr_opacity_micromap.h, which checks each value
 * against the Vulkan headers where they have it) and by GLSL
 * (glsl/ommx/micromap.glsl), so it may use nothing but #define of unsigned
 * integer constants. docs/semantics.md says what each one means.
 */
#ifndef OMMX_CONSTANTS_H
#define OMMX_CONSTANTS_H

/* VkOpacityMicromapFormatKHR */
#define OMMX_FORMAT_2_STATE 1u
#define OMMX_FORMAT_4_STATE 2u

/* VkOpacityMicromapStateKHR: the 2-bit value of one micro-triangle. */
#define OMMX_STATE_TRANSPARENT 0u
#define OMMX_STATE_OPAQUE 1u
#define OMMX_STATE_UNKNOWN_TRANSPARENT 2u
#define OMMX_STATE_UNKNOWN_OPAQUE 3u

/* VkOpacityMicromapSpecialIndexKHR, as the two's-complement 32-bit pattern
 * (-1 .. -4). A 16- or 8-bit index names them by its own all-ones patterns
 * (0xFFFF..0xFFFC, 0xFF..0xFC): ommx::specialIndexOf. */
#define OMMX_SPECIAL_INDEX_FULLY_TRANSPARENT 0xFFFFFFFFu
#define OMMX_SPECIAL_INDEX_FULLY_OPAQUE 0xFFFFFFFEu
#define OMMX_SPECIAL_INDEX_FULLY_UNKNOWN_TRANSPARENT 0xFFFFFFFDu
#define OMMX_SPECIAL_INDEX_FULLY_UNKNOWN_OPAQUE 0xFFFFFFFCu

/* VkIndexType values a micromap index buffer may have (UINT8 is KHR only). */
#define OMMX_INDEX_TYPE_UINT16 0u
#define OMMX_INDEX_TYPE_UINT32 1u
#define OMMX_INDEX_TYPE_NONE 1000165000u
#define OMMX_INDEX_TYPE_UINT8 1000265000u

/* VkGeometryInstanceFlagBitsKHR, with the extension's two additions. */
#define OMMX_INSTANCE_TRIANGLE_FACING_CULL_DISABLE 0x1u
#define OMMX_INSTANCE_TRIANGLE_FLIP_FACING 0x2u
#define OMMX_INSTANCE_FORCE_OPAQUE 0x4u
#define OMMX_INSTANCE_FORCE_NO_OPAQUE 0x8u
#define OMMX_INSTANCE_FORCE_2_STATE 0x10u
#define OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS 0x20u

/* VkGeometryFlagBitsKHR */
#define OMMX_GEOMETRY_FLAG_OPAQUE 0x1u
#define OMMX_GEOMETRY_FLAG_NO_DUPLICATE_ANY_HIT 0x2u

/* VkBuildAccelerationStructureFlagBitsKHR added by the extension. */
#define OMMX_BUILD_ALLOW_OPACITY_MICROMAP_UPDATE 0x40u
#define OMMX_BUILD_ALLOW_DISABLE_OPACITY_MICROMAPS 0x80u
#define OMMX_BUILD_MICROMAP_LOSSY 0x400u

/* SPIR-V RayFlagsMask (gl_RayFlags*EXT), with the extension's addition. */
#define OMMX_RAY_NONE 0x0u
#define OMMX_RAY_OPAQUE 0x1u
#define OMMX_RAY_NO_OPAQUE 0x2u
#define OMMX_RAY_TERMINATE_ON_FIRST_HIT 0x4u
#define OMMX_RAY_SKIP_CLOSEST_HIT_SHADER 0x8u
#define OMMX_RAY_CULL_BACK_FACING_TRIANGLES 0x10u
#define OMMX_RAY_CULL_FRONT_FACING_TRIANGLES 0x20u
#define OMMX_RAY_CULL_OPAQUE 0x40u
#define OMMX_RAY_CULL_NO_OPAQUE 0x80u
#define OMMX_RAY_SKIP_TRIANGLES 0x100u
#define OMMX_RAY_SKIP_AABBS 0x200u
#define OMMX_RAY_FORCE_2_STATE 0x400u

/* Ray flags the driver must not see on emulated geometry, applied by the
 * lookup instead (docs/semantics.md, "What the emulation changes"): Opaque
 * would commit micro-triangles the micromap drops, CullNoOpaque would cull
 * micromap geometry before its opaque micro-triangles are seen, and 0x400 is
 * not a valid flag without the extension. */
#define OMMX_RAY_FLAGS_EMULATED (OMMX_RAY_OPAQUE | OMMX_RAY_CULL_NO_OPAQUE | OMMX_RAY_FORCE_2_STATE)

/* What traversal does with a candidate (ommx::CandidateOutcome). */
#define OMMX_OUTCOME_IGNORED 0u
#define OMMX_OUTCOME_CULLED 1u
#define OMMX_OUTCOME_OPAQUE 2u
#define OMMX_OUTCOME_NON_OPAQUE 3u

/* The highest subdivisionLevel the format can address (4^15 micro-triangles). */
#define OMMX_MAX_SUBDIVISION_LEVEL 15u

/* SPIR-V enumerants of SPV_EXT/KHR_opacity_micromap. */
#define OMMX_SPV_CAPABILITY_RAY_TRACING_OPACITY_MICROMAP 5381u
#define OMMX_SPV_CAPABILITY_OPACITY_MICROMAP_EXECUTION_MODE 6032u
#define OMMX_SPV_EXECUTION_MODE_OPACITY_MICROMAP_ID 6031u
/* layout(constant_id = 1045) gl_EnableOpacityMicromapEXT */
#define OMMX_SPV_ENABLE_OPACITY_MICROMAP_SPEC_ID 1045u

#endif /* OMMX_CONSTANTS_H */
