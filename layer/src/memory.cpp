// The layer's own buffers: registry, query results, acceleration-structure
// records. Each is one buffer with its own allocation; they are few and
// long-lived (per device, per query pool, per acceleration structure).
#include <algorithm>
#include <cstring>

#include "buffer_update.h"
#include "layer.h"

namespace ommx::layer {

VkResult createLayerBuffer(DeviceData& d, VkDeviceSize size, bool hostVisible, LayerBuffer& out) {
  out = {};
  VkBufferCreateInfo b{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  b.size = std::max<VkDeviceSize>(size, 16);
  // Driver instances written by the TLAS prep are build inputs; the rest
  // is read and written by layer shaders and vkCmdUpdateBuffer/CopyBuffer.
  b.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT |
            VK_BUFFER_USAGE_TRANSFER_DST_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT |
            VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_BIT_KHR;
  VkResult r = d.vk.CreateBuffer(d.device, &b, nullptr, &out.buffer);
  if (r != VK_SUCCESS) return r;
  VkMemoryRequirements req;
  d.vk.GetBufferMemoryRequirements(d.device, out.buffer, &req);
  const VkMemoryPropertyFlags want =
      hostVisible ? VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT
                  : VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
  uint32_t type = UINT32_MAX;
  for (uint32_t i = 0; i < d.memory.memoryTypeCount && type == UINT32_MAX; ++i)
    if ((req.memoryTypeBits & (1u << i)) && (d.memory.memoryTypes[i].propertyFlags & want) == want)
      type = i;
  for (uint32_t i = 0; i < d.memory.memoryTypeCount && type == UINT32_MAX && !hostVisible; ++i)
    if (req.memoryTypeBits & (1u << i)) type = i;  // no device-local type: any will do
  if (type == UINT32_MAX) {
    destroyLayerBuffer(d, out);
    return VK_ERROR_OUT_OF_DEVICE_MEMORY;
  }
  VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO, nullptr,
                                  VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT, 0};
  VkMemoryAllocateInfo a{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, &flags, req.size, type};
  r = d.vk.AllocateMemory(d.device, &a, nullptr, &out.memory);
  if (r == VK_SUCCESS) r = d.vk.BindBufferMemory(d.device, out.buffer, out.memory, 0);
  void* mapped = nullptr;
  if (r == VK_SUCCESS && hostVisible)
    r = d.vk.MapMemory(d.device, out.memory, 0, VK_WHOLE_SIZE, 0, &mapped);
  if (r != VK_SUCCESS) {
    destroyLayerBuffer(d, out);
    return r;
  }
  out.size = b.size;
  out.mapped = static_cast<uint8_t*>(mapped);
  if (out.mapped) std::memset(out.mapped, 0, b.size);
  VkBufferDeviceAddressInfo ai{VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO, nullptr, out.buffer};
  out.address = d.vk.GetBufferDeviceAddress(d.device, &ai);
  return VK_SUCCESS;
}

void destroyLayerBuffer(DeviceData& d, LayerBuffer& b) {
  if (b.buffer) d.vk.DestroyBuffer(d.device, b.buffer, nullptr);
  if (b.memory) d.vk.FreeMemory(d.device, b.memory, nullptr);
  b = {};
}

// vkCmdUpdateBuffer takes at most 65536 bytes a call.
void updateBuffer(DeviceData& d, VkCommandBuffer cb, VkBuffer buffer, VkDeviceSize offset,
                  const void* data, VkDeviceSize bytes) {
  constexpr VkDeviceSize kChunk = 65536;
  for (VkDeviceSize at = 0; at < bytes; at += kChunk)
    d.vk.CmdUpdateBuffer(cb, buffer, offset + at, std::min(kChunk, bytes - at),
                         static_cast<const uint8_t*>(data) + at);
}

}  // namespace ommx::layer
