// Set 0 of a rawvk program (compute or ray tracing): its layout, a pool and
// the one set, with every binding that names a resource written.
#pragma once

#include <vulkan/vulkan.h>

#include <vector>

namespace rawvk {

struct Binding {
  uint32_t binding = 0;
  VkDescriptorType type = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  VkBuffer buffer = VK_NULL_HANDLE;  // storage buffers: the whole buffer
  VkAccelerationStructureKHR accelerationStructure = VK_NULL_HANDLE;
  VkImageView view = VK_NULL_HANDLE;  // combined image samplers
  VkSampler sampler = VK_NULL_HANDLE;
};

struct DescriptorSet {
  VkDescriptorSetLayout layout = VK_NULL_HANDLE;
  VkDescriptorPool pool = VK_NULL_HANDLE;
  VkDescriptorSet set = VK_NULL_HANDLE;
};

DescriptorSet createDescriptorSet(VkDevice device, const std::vector<Binding>& bindings,
                                  VkShaderStageFlags stages);  // throws Error
void destroyDescriptorSet(VkDevice device, DescriptorSet& set);

}  // namespace rawvk
