// VK_KHR_maintenance5's "flags given elsewhere" structures, which the
// packaged Vulkan headers (1.3.239) predate: buffer usage and pipeline
// create flags as 64-bit masks chained to the create info, replacing the
// 32-bit member when present. Values and layouts are the registry's
// (vk.xml, VK_KHR_maintenance5 is extension 471); the 64-bit bits below 2^31
// equal their 32-bit twins, checked against the headers.
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>

namespace ommx::vk5 {

inline constexpr VkStructureType kStructureTypePhysicalDeviceMaintenance5Features =
    VkStructureType(1000470000);
inline constexpr VkStructureType kStructureTypePipelineCreateFlags2CreateInfo =
    VkStructureType(1000470005);
inline constexpr VkStructureType kStructureTypeBufferUsageFlags2CreateInfo =
    VkStructureType(1000470006);

using BufferUsageFlags2 = uint64_t;
using PipelineCreateFlags2 = uint64_t;

// VkBufferUsageFlags2CreateInfoKHR: chained to VkBufferCreateInfo (and the
// create info of vkGetDeviceBufferMemoryRequirements), `usage` replaces
// VkBufferCreateInfo::usage, which is then ignored.
struct BufferUsageFlags2CreateInfo {
  VkStructureType sType;
  const void* pNext;
  BufferUsageFlags2 usage;
};
static_assert(sizeof(BufferUsageFlags2CreateInfo) == 24 &&
              offsetof(BufferUsageFlags2CreateInfo, usage) == 16);

// VkPipelineCreateFlags2CreateInfoKHR: chained to a pipeline create info,
// `flags` replaces its `flags`.
struct PipelineCreateFlags2CreateInfo {
  VkStructureType sType;
  const void* pNext;
  PipelineCreateFlags2 flags;
};
static_assert(sizeof(PipelineCreateFlags2CreateInfo) == 24 &&
              offsetof(PipelineCreateFlags2CreateInfo, flags) == 16);

// VkPhysicalDeviceMaintenance5FeaturesKHR.
struct PhysicalDeviceMaintenance5Features {
  VkStructureType sType;
  void* pNext;
  VkBool32 maintenance5;
};
static_assert(sizeof(PhysicalDeviceMaintenance5Features) == 24);

// VkBufferUsageFlagBits2 the layer reads or adds.
inline constexpr BufferUsageFlags2 kBufferUsage2TransferSrc = 0x00000001ull;
inline constexpr BufferUsageFlags2 kBufferUsage2TransferDst = 0x00000002ull;
inline constexpr BufferUsageFlags2 kBufferUsage2StorageBuffer = 0x00000020ull;
inline constexpr BufferUsageFlags2 kBufferUsage2ShaderDeviceAddress = 0x00020000ull;
inline constexpr BufferUsageFlags2 kBufferUsage2MicromapBuildInputReadOnly = 0x00800000ull;
inline constexpr BufferUsageFlags2 kBufferUsage2MicromapStorage = 0x01000000ull;
static_assert(kBufferUsage2TransferSrc == VK_BUFFER_USAGE_TRANSFER_SRC_BIT &&
              kBufferUsage2TransferDst == VK_BUFFER_USAGE_TRANSFER_DST_BIT &&
              kBufferUsage2StorageBuffer == VK_BUFFER_USAGE_STORAGE_BUFFER_BIT &&
              kBufferUsage2ShaderDeviceAddress == VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT &&
              kBufferUsage2MicromapBuildInputReadOnly ==
                  VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT &&
              kBufferUsage2MicromapStorage == VK_BUFFER_USAGE_MICROMAP_STORAGE_BIT_EXT);

// VK_PIPELINE_CREATE_2_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT, the same bit as
// in VkPipelineCreateFlags.
inline constexpr PipelineCreateFlags2 kPipelineCreate2RayTracingOpacityMicromap = 0x01000000ull;
static_assert(kPipelineCreate2RayTracingOpacityMicromap ==
              VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT);

}  // namespace ommx::vk5
