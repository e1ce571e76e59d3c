#include "ommx/runtime/table_buffer.h"

#include <cstring>
#include <utility>

namespace ommx::vk {

TableBuffer& TableBuffer::operator=(TableBuffer&& o) noexcept {
  if (this != &o) {
    destroy();
    device_ = std::exchange(o.device_, VK_NULL_HANDLE);
    buffer_ = std::exchange(o.buffer_, VK_NULL_HANDLE);
    memory_ = std::exchange(o.memory_, VK_NULL_HANDLE);
    mapped_ = std::exchange(o.mapped_, nullptr);
    capacity_ = std::exchange(o.capacity_, 0);
    used_ = std::exchange(o.used_, 0);
  }
  return *this;
}

void TableBuffer::destroy() {
  if (!device_) return;
  if (buffer_) vkDestroyBuffer(device_, buffer_, nullptr);
  if (memory_) vkFreeMemory(device_, memory_, nullptr);
  device_ = VK_NULL_HANDLE;
  buffer_ = VK_NULL_HANDLE;
  memory_ = VK_NULL_HANDLE;
  mapped_ = nullptr;
  capacity_ = used_ = 0;
}

VkResult TableBuffer::upload(VkPhysicalDevice physicalDevice, VkDevice device,
                             const SceneTables& tables) {
  const VkDeviceSize size = tables.sizeBytes();
  if (device_ != device || size > capacity_) {
    destroy();
    VkBufferCreateInfo bci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bci.size = size;
    bci.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
    if (VkResult r = vkCreateBuffer(device, &bci, nullptr, &buffer_); r != VK_SUCCESS) return r;
    device_ = device;
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(device, buffer_, &req);
    VkPhysicalDeviceMemoryProperties mp;
    vkGetPhysicalDeviceMemoryProperties(physicalDevice, &mp);
    const VkMemoryPropertyFlags want =
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
    uint32_t type = UINT32_MAX;
    // Prefer device-local host-visible memory where the device has it.
    for (int pass = 0; pass < 2 && type == UINT32_MAX; ++pass)
      for (uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
        const VkMemoryPropertyFlags f = mp.memoryTypes[i].propertyFlags;
        if (!(req.memoryTypeBits & (1u << i)) || (f & want) != want) continue;
        if (pass == 0 && !(f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT)) continue;
        type = i;
        break;
      }
    if (type == UINT32_MAX) {
      destroy();
      return VK_ERROR_FEATURE_NOT_PRESENT;
    }
    VkMemoryAllocateInfo mai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    mai.allocationSize = req.size;
    mai.memoryTypeIndex = type;
    if (VkResult r = vkAllocateMemory(device, &mai, nullptr, &memory_); r != VK_SUCCESS) {
      destroy();
      return r;
    }
    if (VkResult r = vkBindBufferMemory(device, buffer_, memory_, 0); r != VK_SUCCESS) {
      destroy();
      return r;
    }
    if (VkResult r = vkMapMemory(device, memory_, 0, VK_WHOLE_SIZE, 0, &mapped_); r != VK_SUCCESS) {
      destroy();
      return r;
    }
    capacity_ = size;
  }
  std::memcpy(mapped_, tables.words().data(), size);
  used_ = size;
  return VK_SUCCESS;
}

void TableBuffer::writeDescriptor(VkDescriptorSet set, uint32_t binding) const {
  VkDescriptorBufferInfo info{buffer_, 0, used_};
  VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
  w.dstSet = set;
  w.dstBinding = binding;
  w.descriptorCount = 1;
  w.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  w.pBufferInfo = &info;
  vkUpdateDescriptorSets(device_, 1, &w, 0, nullptr);
}

}  // namespace ommx::vk
