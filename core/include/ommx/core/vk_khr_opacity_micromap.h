// Binary-compatible mirrors of the VK_KHR_opacity_micromap structures and
// enumerants. The packaged Vulkan headers (1.3.239) predate the KHR
// extension; they do carry VK_EXT_opacity_micromap, whose structures the KHR
// ones share, and the layouts are checked against those below.
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>

#include "ommx/constants.h"

namespace ommx {

// The values come from the one definition shared with GLSL and the pass
// (ommx/constants.h); each is checked against the Vulkan headers below where
// the headers have it.

// VkOpacityMicromapFormatKHR
enum OpacityMicromapFormat : uint32_t {
  kFormat2State = OMMX_FORMAT_2_STATE,
  kFormat4State = OMMX_FORMAT_4_STATE,
};

// VkOpacityMicromapSpecialIndexKHR
enum OpacityMicromapSpecialIndex : int32_t {
  kSpecialFullyTransparent = int32_t(OMMX_SPECIAL_INDEX_FULLY_TRANSPARENT),
  kSpecialFullyOpaque = int32_t(OMMX_SPECIAL_INDEX_FULLY_OPAQUE),
  kSpecialFullyUnknownTransparent = int32_t(OMMX_SPECIAL_INDEX_FULLY_UNKNOWN_TRANSPARENT),
  kSpecialFullyUnknownOpaque = int32_t(OMMX_SPECIAL_INDEX_FULLY_UNKNOWN_OPAQUE),
};

// VkIndexType values that may index a micromap (UINT8 is KHR only).
enum MicromapIndexType : uint32_t {
  kIndexTypeUint16 = OMMX_INDEX_TYPE_UINT16,
  kIndexTypeUint32 = OMMX_INDEX_TYPE_UINT32,
  kIndexTypeNone = OMMX_INDEX_TYPE_NONE,
  kIndexTypeUint8 = OMMX_INDEX_TYPE_UINT8,
};

// VkGeometryInstanceFlagBitsKHR, with the extension's two additions.
enum InstanceFlagBits : uint32_t {
  kInstanceTriangleFacingCullDisable = OMMX_INSTANCE_TRIANGLE_FACING_CULL_DISABLE,
  kInstanceTriangleFlipFacing = OMMX_INSTANCE_TRIANGLE_FLIP_FACING,
  kInstanceForceOpaque = OMMX_INSTANCE_FORCE_OPAQUE,
  kInstanceForceNoOpaque = OMMX_INSTANCE_FORCE_NO_OPAQUE,
  kInstanceForceOpacityMicromap2State = OMMX_INSTANCE_FORCE_2_STATE,
  kInstanceDisableOpacityMicromaps = OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS,
};

// SPIR-V RayFlagsMask (gl_RayFlags*EXT), with the extension's addition.
enum RayFlagBits : uint32_t {
  kRayNone = OMMX_RAY_NONE,
  kRayOpaque = OMMX_RAY_OPAQUE,
  kRayNoOpaque = OMMX_RAY_NO_OPAQUE,
  kRayTerminateOnFirstHit = OMMX_RAY_TERMINATE_ON_FIRST_HIT,
  kRaySkipClosestHitShader = OMMX_RAY_SKIP_CLOSEST_HIT_SHADER,
  kRayCullBackFacingTriangles = OMMX_RAY_CULL_BACK_FACING_TRIANGLES,
  kRayCullFrontFacingTriangles = OMMX_RAY_CULL_FRONT_FACING_TRIANGLES,
  kRayCullOpaque = OMMX_RAY_CULL_OPAQUE,
  kRayCullNoOpaque = OMMX_RAY_CULL_NO_OPAQUE,
  kRaySkipTriangles = OMMX_RAY_SKIP_TRIANGLES,
  kRaySkipAabbs = OMMX_RAY_SKIP_AABBS,
  kRayForceOpacityMicromap2State = OMMX_RAY_FORCE_2_STATE,
};

// VkBuildAccelerationStructureFlagBitsKHR added by the extension.
enum BuildFlagBits : uint32_t {
  kBuildAllowOpacityMicromapUpdate = OMMX_BUILD_ALLOW_OPACITY_MICROMAP_UPDATE,
  kBuildAllowDisableOpacityMicromaps = OMMX_BUILD_ALLOW_DISABLE_OPACITY_MICROMAPS,
  kBuildMicromapLossy = OMMX_BUILD_MICROMAP_LOSSY,
};

// VkMicromapUsageKHR: one bin of a micromap's histogram.
struct MicromapUsageKHR {
  uint32_t count;
  uint32_t subdivisionLevel;
  uint32_t format;
};

// VkMicromapTriangleKHR: the 8-byte record of one micromap triangle.
struct MicromapTriangleKHR {
  uint32_t dataOffset;
  uint16_t subdivisionLevel;
  uint16_t format;
};

// VkPhysicalDeviceOpacityMicromapFeaturesKHR (the KHR structure has just
// this one feature).
struct PhysicalDeviceOpacityMicromapFeaturesKHR {
  VkStructureType sType;
  void* pNext;
  VkBool32 micromap;
};

// VkPhysicalDeviceOpacityMicromapPropertiesKHR. The first members are those
// of the EXT properties; KHR adds the lossy level and the triangle limit.
struct PhysicalDeviceOpacityMicromapPropertiesKHR {
  VkStructureType sType;
  void* pNext;
  uint32_t maxOpacity2StateSubdivisionLevel;
  uint32_t maxOpacity4StateSubdivisionLevel;
  uint32_t maxOpacityLossy4StateSubdivisionLevel;
  uint64_t maxMicromapTriangles;
};

// VkAccelerationStructureTrianglesOpacityMicromapKHR without the Vulkan
// handles: the host-side description of one geometry's micromap binding.
// `indexData` points at host memory (the emulation reads indices on the
// host when it builds its tables); micromap is the runtime's micromap or
// null.
class Micromap;
struct TrianglesOpacityMicromap {
  MicromapIndexType indexType = kIndexTypeNone;
  const void* indexData = nullptr;
  size_t indexStride = 0;
  uint32_t baseTriangle = 0;
  const Micromap* micromap = nullptr;
};

// The layouts as the registry gives them (x86-64 and every LP64/LLP64 ABI:
// pointers 8 bytes, uint64_t 8-aligned), and the members the EXT structures
// share checked against the packaged headers.
#define OMMX_CHECK_MEMBER(mirror, ext, member)                       \
  static_assert(offsetof(mirror, member) == offsetof(ext, member) && \
                sizeof(mirror::member) == sizeof(ext::member))
static_assert(sizeof(MicromapUsageKHR) == 12 &&
              sizeof(MicromapUsageKHR) == sizeof(VkMicromapUsageEXT));
OMMX_CHECK_MEMBER(MicromapUsageKHR, VkMicromapUsageEXT, count);
OMMX_CHECK_MEMBER(MicromapUsageKHR, VkMicromapUsageEXT, subdivisionLevel);
OMMX_CHECK_MEMBER(MicromapUsageKHR, VkMicromapUsageEXT, format);
static_assert(sizeof(MicromapTriangleKHR) == 8 &&
              sizeof(MicromapTriangleKHR) == sizeof(VkMicromapTriangleEXT));
OMMX_CHECK_MEMBER(MicromapTriangleKHR, VkMicromapTriangleEXT, dataOffset);
OMMX_CHECK_MEMBER(MicromapTriangleKHR, VkMicromapTriangleEXT, subdivisionLevel);
OMMX_CHECK_MEMBER(MicromapTriangleKHR, VkMicromapTriangleEXT, format);
static_assert(sizeof(PhysicalDeviceOpacityMicromapFeaturesKHR) == 24);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapFeaturesKHR,
                  VkPhysicalDeviceOpacityMicromapFeaturesEXT, sType);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapFeaturesKHR,
                  VkPhysicalDeviceOpacityMicromapFeaturesEXT, pNext);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapFeaturesKHR,
                  VkPhysicalDeviceOpacityMicromapFeaturesEXT, micromap);
static_assert(sizeof(PhysicalDeviceOpacityMicromapPropertiesKHR) == 40);
static_assert(offsetof(PhysicalDeviceOpacityMicromapPropertiesKHR,
                       maxOpacityLossy4StateSubdivisionLevel) == 24);
static_assert(offsetof(PhysicalDeviceOpacityMicromapPropertiesKHR, maxMicromapTriangles) == 32);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapPropertiesKHR,
                  VkPhysicalDeviceOpacityMicromapPropertiesEXT, sType);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapPropertiesKHR,
                  VkPhysicalDeviceOpacityMicromapPropertiesEXT, pNext);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapPropertiesKHR,
                  VkPhysicalDeviceOpacityMicromapPropertiesEXT, maxOpacity2StateSubdivisionLevel);
OMMX_CHECK_MEMBER(PhysicalDeviceOpacityMicromapPropertiesKHR,
                  VkPhysicalDeviceOpacityMicromapPropertiesEXT, maxOpacity4StateSubdivisionLevel);
#undef OMMX_CHECK_MEMBER

// The shared constants against the Vulkan headers' enumerants.
static_assert(OMMX_FORMAT_2_STATE == VK_OPACITY_MICROMAP_FORMAT_2_STATE_EXT);
static_assert(OMMX_FORMAT_4_STATE == VK_OPACITY_MICROMAP_FORMAT_4_STATE_EXT);
static_assert(int32_t(OMMX_SPECIAL_INDEX_FULLY_TRANSPARENT) ==
              VK_OPACITY_MICROMAP_SPECIAL_INDEX_FULLY_TRANSPARENT_EXT);
static_assert(int32_t(OMMX_SPECIAL_INDEX_FULLY_OPAQUE) ==
              VK_OPACITY_MICROMAP_SPECIAL_INDEX_FULLY_OPAQUE_EXT);
static_assert(int32_t(OMMX_SPECIAL_INDEX_FULLY_UNKNOWN_TRANSPARENT) ==
              VK_OPACITY_MICROMAP_SPECIAL_INDEX_FULLY_UNKNOWN_TRANSPARENT_EXT);
static_assert(int32_t(OMMX_SPECIAL_INDEX_FULLY_UNKNOWN_OPAQUE) ==
              VK_OPACITY_MICROMAP_SPECIAL_INDEX_FULLY_UNKNOWN_OPAQUE_EXT);
static_assert(OMMX_INDEX_TYPE_UINT16 == VK_INDEX_TYPE_UINT16);
static_assert(OMMX_INDEX_TYPE_UINT32 == VK_INDEX_TYPE_UINT32);
static_assert(OMMX_INDEX_TYPE_NONE == VK_INDEX_TYPE_NONE_KHR);
static_assert(OMMX_INDEX_TYPE_UINT8 == VK_INDEX_TYPE_UINT8_EXT);
static_assert(OMMX_INSTANCE_TRIANGLE_FACING_CULL_DISABLE ==
              VK_GEOMETRY_INSTANCE_TRIANGLE_FACING_CULL_DISABLE_BIT_KHR);
static_assert(OMMX_INSTANCE_TRIANGLE_FLIP_FACING ==
              VK_GEOMETRY_INSTANCE_TRIANGLE_FLIP_FACING_BIT_KHR);
static_assert(OMMX_INSTANCE_FORCE_OPAQUE == VK_GEOMETRY_INSTANCE_FORCE_OPAQUE_BIT_KHR);
static_assert(OMMX_INSTANCE_FORCE_NO_OPAQUE == VK_GEOMETRY_INSTANCE_FORCE_NO_OPAQUE_BIT_KHR);
static_assert(OMMX_INSTANCE_FORCE_2_STATE ==
              VK_GEOMETRY_INSTANCE_FORCE_OPACITY_MICROMAP_2_STATE_EXT);
static_assert(OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS ==
              VK_GEOMETRY_INSTANCE_DISABLE_OPACITY_MICROMAPS_EXT);
static_assert(OMMX_GEOMETRY_FLAG_OPAQUE == VK_GEOMETRY_OPAQUE_BIT_KHR);
static_assert(OMMX_GEOMETRY_FLAG_NO_DUPLICATE_ANY_HIT ==
              VK_GEOMETRY_NO_DUPLICATE_ANY_HIT_INVOCATION_BIT_KHR);
static_assert(OMMX_BUILD_ALLOW_OPACITY_MICROMAP_UPDATE ==
              VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_OPACITY_MICROMAP_UPDATE_EXT);
static_assert(OMMX_BUILD_ALLOW_DISABLE_OPACITY_MICROMAPS ==
              VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT);
static_assert(OMMX_MAX_SUBDIVISION_LEVEL == 15u);

}  // namespace ommx
