// The storage buffer lowered shaders read the ommx tables from, on the
// application's own device. Vulkan-native: every call returns a VkResult;
// no global state, so any number of scenes and devices can coexist.
//
//   ommx::vk::TableBuffer tables;
//   VkResult r = tables.upload(physicalDevice, device, sceneTables);   // creates or grows
//   tables.writeDescriptor(descriptorSet, binding);  // at the set/binding the pass reported
#pragma once

#include <vulkan/vulkan.h>

#include "ommx/runtime/scene_tables.h"

namespace ommx::vk {

class TableBuffer {
 public:
  TableBuffer() = default;
  TableBuffer(const TableBuffer&) = delete;
  TableBuffer& operator=(const TableBuffer&) = delete;
  TableBuffer(TableBuffer&& other) noexcept { *this = std::move(other); }
  TableBuffer& operator=(TableBuffer&& other) noexcept;
  ~TableBuffer() { destroy(); }

  // Copies the tables into a host-visible storage buffer, (re)creating it
  // when it is missing or too small. The device must not be using the buffer.
  VkResult upload(VkPhysicalDevice physicalDevice, VkDevice device, const SceneTables& tables);

  // Points (set, binding) at the whole table buffer.
  void writeDescriptor(VkDescriptorSet set, uint32_t binding) const;

  VkBuffer buffer() const { return buffer_; }
  VkDeviceSize size() const { return used_; }
  void destroy();

 private:
  VkDevice device_ = VK_NULL_HANDLE;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  void* mapped_ = nullptr;
  VkDeviceSize capacity_ = 0, used_ = 0;
};

}  // namespace ommx::vk
