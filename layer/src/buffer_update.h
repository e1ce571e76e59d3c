// Writes of host data into buffers on the GPU timeline (memory.cpp).
#pragma once

#include <vulkan/vulkan.h>

namespace ommx::layer {

struct DeviceData;

// Records `bytes` of `data` into `buffer` at `offset` with vkCmdUpdateBuffer,
// in chunks of its 65536-byte limit; offset and size are multiples of 4.
void updateBuffer(DeviceData& d, VkCommandBuffer cb, VkBuffer buffer, VkDeviceSize offset,
                  const void* data, VkDeviceSize bytes);

}  // namespace ommx::layer
