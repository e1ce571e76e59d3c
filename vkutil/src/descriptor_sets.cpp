#include "descriptor_sets.h"

#include <algorithm>

namespace ommx::vk {

Status createSetLayouts(VkDevice dev, std::span<const DescriptorBinding> bindings,
                        VkShaderStageFlags stages, DescriptorLayouts& out) {
  std::map<uint32_t, std::vector<VkDescriptorSetLayoutBinding>> sets;
  uint32_t setCount = 0;
  for (const DescriptorBinding& b : bindings) {
    sets[b.set].push_back({b.binding, b.type, 1, stages, nullptr});
    setCount = std::max(setCount, b.set + 1);
    ++out.typeCounts[b.type];
  }
  for (uint32_t s = 0; s < setCount; ++s) {
    VkDescriptorSetLayoutCreateInfo lci{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    lci.bindingCount = uint32_t(sets[s].size());
    lci.pBindings = sets[s].data();
    VkDescriptorSetLayout l;
    if (VkResult r = vkCreateDescriptorSetLayout(dev, &lci, nullptr, &l); r != VK_SUCCESS)
      return vkError("vkCreateDescriptorSetLayout", r);
    out.sets.push_back(l);
  }
  return {};
}

void destroySetLayouts(VkDevice dev, DescriptorLayouts& layouts) {
  for (auto l : layouts.sets) vkDestroyDescriptorSetLayout(dev, l, nullptr);
  layouts = {};
}

Status allocateSets(VkDevice dev, const DescriptorLayouts& layouts,
                    std::span<const DescriptorBinding> bindings, VkDescriptorPool& pool,
                    std::vector<VkDescriptorSet>& descriptorSets) {
  pool = VK_NULL_HANDLE;
  const uint32_t setCount = uint32_t(layouts.sets.size());
  descriptorSets.assign(setCount, VK_NULL_HANDLE);
  if (!setCount) return {};
  std::vector<VkDescriptorPoolSize> sizes;
  for (auto [t, n] : layouts.typeCounts) sizes.push_back({t, n});
  VkDescriptorPoolCreateInfo dpci{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  dpci.maxSets = setCount;
  dpci.poolSizeCount = uint32_t(sizes.size());
  dpci.pPoolSizes = sizes.data();
  if (VkResult r = vkCreateDescriptorPool(dev, &dpci, nullptr, &pool); r != VK_SUCCESS)
    return vkError("vkCreateDescriptorPool", r);
  VkDescriptorSetAllocateInfo dsai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
  dsai.descriptorPool = pool;
  dsai.descriptorSetCount = setCount;
  dsai.pSetLayouts = layouts.sets.data();
  if (VkResult r = vkAllocateDescriptorSets(dev, &dsai, descriptorSets.data()); r != VK_SUCCESS) {
    vkDestroyDescriptorPool(dev, pool, nullptr);
    pool = VK_NULL_HANDLE;
    return vkError("vkAllocateDescriptorSets", r);
  }
  std::vector<VkDescriptorBufferInfo> bufferInfos(bindings.size());
  std::vector<VkWriteDescriptorSetAccelerationStructureKHR> asInfos(bindings.size());
  std::vector<VkDescriptorImageInfo> imageInfos(bindings.size());
  std::vector<VkWriteDescriptorSet> writes;
  for (size_t i = 0; i < bindings.size(); ++i) {
    const DescriptorBinding& b = bindings[i];
    VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    w.dstSet = descriptorSets[b.set];
    w.dstBinding = b.binding;
    w.descriptorCount = 1;
    w.descriptorType = b.type;
    if (b.type == VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR) {
      asInfos[i].sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET_ACCELERATION_STRUCTURE_KHR;
      asInfos[i].accelerationStructureCount = 1;
      asInfos[i].pAccelerationStructures = &b.accelerationStructure;
      w.pNext = &asInfos[i];
    } else if (b.type == VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER) {
      imageInfos[i] = {b.sampler, b.imageView, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
      w.pImageInfo = &imageInfos[i];
    } else {
      bufferInfos[i] = {b.buffer, 0, VK_WHOLE_SIZE};
      w.pBufferInfo = &bufferInfos[i];
    }
    writes.push_back(w);
  }
  vkUpdateDescriptorSets(dev, uint32_t(writes.size()), writes.data(), 0, nullptr);
  return {};
}

}  // namespace ommx::vk
