#include "rawvk/descriptor_set.h"

#include "rawvk/error.h"

#include <deque>

namespace rawvk {

DescriptorSet createDescriptorSet(VkDevice dev, const std::vector<Binding>& bindings,
                                  VkShaderStageFlags stages) {
  DescriptorSet out;
  std::vector<VkDescriptorSetLayoutBinding> lb;
  std::vector<VkDescriptorPoolSize> sizes;
  for (const Binding& b : bindings) {
    lb.push_back({b.binding, b.type, 1, stages, nullptr});
    sizes.push_back({b.type, 1});
  }
  VkDescriptorSetLayoutCreateInfo sli{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  sli.bindingCount = uint32_t(lb.size());
  sli.pBindings = lb.data();
  check(vkCreateDescriptorSetLayout(dev, &sli, nullptr, &out.layout),
        "vkCreateDescriptorSetLayout");
  VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  dpi.maxSets = 1;
  dpi.poolSizeCount = uint32_t(sizes.size());
  dpi.pPoolSizes = sizes.data();
  check(vkCreateDescriptorPool(dev, &dpi, nullptr, &out.pool), "vkCreateDescriptorPool");
  VkDescriptorSetAllocateInfo dai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO, nullptr, out.pool,
                                  1, &out.layout};
  check(vkAllocateDescriptorSets(dev, &dai, &out.set), "vkAllocateDescriptorSets");

  // The write structures point into these; deques keep them in place.
  std::deque<VkDescriptorBufferInfo> bufferInfos;
  std::deque<VkDescriptorImageInfo> imageInfos;
  std::deque<VkWriteDescriptorSetAccelerationStructureKHR> asInfos;
  std::vector<VkWriteDescriptorSet> writes;
  for (const Binding& b : bindings) {
    // A binding without a resource is left unwritten: the program can be
    // created (to time pipeline creation) but not dispatched.
    if (!b.buffer && !b.accelerationStructure && !b.view) continue;
    VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    w.dstSet = out.set;
    w.dstBinding = b.binding;
    w.descriptorCount = 1;
    w.descriptorType = b.type;
    if (b.type == VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR) {
      auto& a = asInfos.emplace_back();
      a = {VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET_ACCELERATION_STRUCTURE_KHR};
      a.accelerationStructureCount = 1;
      a.pAccelerationStructures = &b.accelerationStructure;
      w.pNext = &a;
    } else if (b.type == VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER) {
      w.pImageInfo = &imageInfos.emplace_back(
          VkDescriptorImageInfo{b.sampler, b.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL});
    } else {
      w.pBufferInfo = &bufferInfos.emplace_back(VkDescriptorBufferInfo{b.buffer, 0, VK_WHOLE_SIZE});
    }
    writes.push_back(w);
  }
  if (!writes.empty())
    vkUpdateDescriptorSets(dev, uint32_t(writes.size()), writes.data(), 0, nullptr);

  return out;
}

void destroyDescriptorSet(VkDevice dev, DescriptorSet& s) {
  if (s.pool) vkDestroyDescriptorPool(dev, s.pool, nullptr);
  if (s.layout) vkDestroyDescriptorSetLayout(dev, s.layout, nullptr);
  s = {};
}

}  // namespace rawvk
