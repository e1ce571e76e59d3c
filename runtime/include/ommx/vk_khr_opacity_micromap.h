// Binary-compatible mirrors of the VK_KHR_opacity_micromap structures and
// enumerants. The packaged Vulkan headers (1.3.239) predate the KHR
// extension; they do carry VK_EXT_opacity_micromap, whose structures the KHR
// ones share, and the layouts are checked against those below.
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>

namespace ommx {

// VkOpacityMicromapFormatKHR
enum OpacityMicromapFormat : uint32_t {
  kFormat2State = 1,  // VK_OPACITY_MICROMAP_FORMAT_2_STATE_KHR
  kFormat4State = 2,  // VK_OPACITY_MICROMAP_FORMAT_4_STATE_KHR
};

// VkOpacityMicromapSpecialIndexKHR
enum OpacityMicromapSpecialIndex : int32_t {
  kSpecialFullyTransparent = -1,
  kSpecialFullyOpaque = -2,
  kSpecialFullyUnknownTransparent = -3,
  kSpecialFullyUnknownOpaque = -4,
};

// VkIndexType values that may index a micromap (UINT8 is KHR only).
enum MicromapIndexType : uint32_t {
  kIndexTypeUint16 = VK_INDEX_TYPE_UINT16,
  kIndexTypeUint32 = VK_INDEX_TYPE_UINT32,
  kIndexTypeNone = VK_INDEX_TYPE_NONE_KHR,
  kIndexTypeUint8 = VK_INDEX_TYPE_UINT8_EXT,
};

// VkGeometryInstanceFlagBitsKHR, with the extension's two additions.
enum InstanceFlagBits : uint32_t {
  kInstanceTriangleFacingCullDisable = 0x1,
  kInstanceTriangleFlipFacing = 0x2,
  kInstanceForceOpaque = 0x4,
  kInstanceForceNoOpaque = 0x8,
  kInstanceForceOpacityMicromap2State = 0x10,
  kInstanceDisableOpacityMicromaps = 0x20,
};

// SPIR-V RayFlagsMask (gl_RayFlags*EXT), with the extension's addition.
enum RayFlagBits : uint32_t {
  kRayNone = 0,
  kRayOpaque = 0x1,
  kRayNoOpaque = 0x2,
  kRayTerminateOnFirstHit = 0x4,
  kRaySkipClosestHitShader = 0x8,
  kRayCullBackFacingTriangles = 0x10,
  kRayCullFrontFacingTriangles = 0x20,
  kRayCullOpaque = 0x40,
  kRayCullNoOpaque = 0x80,
  kRaySkipTriangles = 0x100,
  kRaySkipAabbs = 0x200,
  kRayForceOpacityMicromap2State = 0x400,
};

// VkBuildAccelerationStructureFlagBitsKHR added by the extension.
enum BuildFlagBits : uint32_t {
  kBuildAllowOpacityMicromapUpdate = 0x40,
  kBuildAllowDisableOpacityMicromaps = 0x80,
  kBuildMicromapLossy = 0x400,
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

// VkPhysicalDeviceOpacityMicromapFeaturesKHR (the part we emulate).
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
  uint32_t maxMicromapTriangles;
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

static_assert(sizeof(MicromapUsageKHR) == sizeof(VkMicromapUsageEXT));
static_assert(offsetof(MicromapUsageKHR, count) == offsetof(VkMicromapUsageEXT, count));
static_assert(offsetof(MicromapUsageKHR, subdivisionLevel) ==
              offsetof(VkMicromapUsageEXT, subdivisionLevel));
static_assert(offsetof(MicromapUsageKHR, format) == offsetof(VkMicromapUsageEXT, format));
static_assert(sizeof(MicromapTriangleKHR) == sizeof(VkMicromapTriangleEXT));
static_assert(sizeof(MicromapTriangleKHR) == 8);
static_assert(offsetof(MicromapTriangleKHR, dataOffset) ==
              offsetof(VkMicromapTriangleEXT, dataOffset));
static_assert(offsetof(MicromapTriangleKHR, subdivisionLevel) ==
              offsetof(VkMicromapTriangleEXT, subdivisionLevel));
static_assert(offsetof(MicromapTriangleKHR, format) == offsetof(VkMicromapTriangleEXT, format));
static_assert(offsetof(PhysicalDeviceOpacityMicromapPropertiesKHR,
                       maxOpacity2StateSubdivisionLevel) ==
              offsetof(VkPhysicalDeviceOpacityMicromapPropertiesEXT,
                       maxOpacity2StateSubdivisionLevel));
static_assert(offsetof(PhysicalDeviceOpacityMicromapPropertiesKHR,
                       maxOpacity4StateSubdivisionLevel) ==
              offsetof(VkPhysicalDeviceOpacityMicromapPropertiesEXT,
                       maxOpacity4StateSubdivisionLevel));
static_assert(uint32_t(kFormat2State) == VK_OPACITY_MICROMAP_FORMAT_2_STATE_EXT);
static_assert(uint32_t(kFormat4State) == VK_OPACITY_MICROMAP_FORMAT_4_STATE_EXT);
static_assert(int32_t(kSpecialFullyUnknownOpaque) ==
              VK_OPACITY_MICROMAP_SPECIAL_INDEX_FULLY_UNKNOWN_OPAQUE_EXT);
static_assert(uint32_t(kInstanceDisableOpacityMicromaps) ==
              VK_GEOMETRY_INSTANCE_DISABLE_OPACITY_MICROMAPS_EXT);
static_assert(uint32_t(kInstanceForceOpacityMicromap2State) ==
              VK_GEOMETRY_INSTANCE_FORCE_OPACITY_MICROMAP_2_STATE_EXT);
static_assert(uint32_t(kBuildAllowDisableOpacityMicromaps) ==
              VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT);

}  // namespace ommx
