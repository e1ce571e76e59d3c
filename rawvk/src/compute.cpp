#include "rawvk/compute.h"

#include <chrono>
#include <deque>

namespace rawvk {
namespace {
double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

ComputeProgram::ComputeProgram(Device& device, std::span<const uint32_t> spirv,
                               const std::vector<Binding>& bindings, uint32_t pushConstantBytes,
                               const std::vector<std::pair<uint32_t, uint32_t>>& specialization)
    : device_(device), pushBytes_(pushConstantBytes) {
  VkDevice dev = device_.device;
  std::vector<VkDescriptorSetLayoutBinding> lb;
  std::vector<VkDescriptorPoolSize> sizes;
  for (const Binding& b : bindings) {
    lb.push_back({b.binding, b.type, 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr});
    sizes.push_back({b.type, 1});
  }
  VkDescriptorSetLayoutCreateInfo sli{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  sli.bindingCount = uint32_t(lb.size());
  sli.pBindings = lb.data();
  check(vkCreateDescriptorSetLayout(dev, &sli, nullptr, &setLayout_),
        "vkCreateDescriptorSetLayout");
  VkPushConstantRange range{VK_SHADER_STAGE_COMPUTE_BIT, 0, pushBytes_};
  VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pli.setLayoutCount = 1;
  pli.pSetLayouts = &setLayout_;
  pli.pushConstantRangeCount = pushBytes_ ? 1 : 0;
  pli.pPushConstantRanges = &range;
  check(vkCreatePipelineLayout(dev, &pli, nullptr, &layout_), "vkCreatePipelineLayout");
  VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  dpi.maxSets = 1;
  dpi.poolSizeCount = uint32_t(sizes.size());
  dpi.pPoolSizes = sizes.data();
  check(vkCreateDescriptorPool(dev, &dpi, nullptr, &pool_), "vkCreateDescriptorPool");
  VkDescriptorSetAllocateInfo dai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO, nullptr, pool_, 1,
                                  &setLayout_};
  check(vkAllocateDescriptorSets(dev, &dai, &set_), "vkAllocateDescriptorSets");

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
    w.dstSet = set_;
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

  auto t0 = std::chrono::steady_clock::now();
  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = spirv.size_bytes();
  mi.pCode = spirv.data();
  VkShaderModule module = VK_NULL_HANDLE;
  check(vkCreateShaderModule(dev, &mi, nullptr, &module), "vkCreateShaderModule");
  moduleSeconds = since(t0);
  std::vector<VkSpecializationMapEntry> entries;
  std::vector<uint32_t> values;
  for (const auto& [id, value] : specialization) {
    entries.push_back({id, uint32_t(values.size() * 4), 4});
    values.push_back(value);
  }
  VkSpecializationInfo spec{uint32_t(entries.size()), entries.data(), values.size() * 4,
                            values.data()};
  VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
  ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  ci.stage.module = module;
  ci.stage.pName = "main";
  ci.stage.pSpecializationInfo = entries.empty() ? nullptr : &spec;
  ci.layout = layout_;
  t0 = std::chrono::steady_clock::now();
  const VkResult r = vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &ci, nullptr, &pipeline_);
  pipelineSeconds = since(t0);
  vkDestroyShaderModule(dev, module, nullptr);
  if (r != VK_SUCCESS) {
    destroy();  // a constructor that throws runs no destructor
    check(r, "vkCreateComputePipelines");
  }
}

ComputeProgram::~ComputeProgram() { destroy(); }

void ComputeProgram::destroy() {
  VkDevice dev = device_.device;
  if (pipeline_) vkDestroyPipeline(dev, pipeline_, nullptr);
  if (pool_) vkDestroyDescriptorPool(dev, pool_, nullptr);
  if (layout_) vkDestroyPipelineLayout(dev, layout_, nullptr);
  if (setLayout_) vkDestroyDescriptorSetLayout(dev, setLayout_, nullptr);
  pipeline_ = VK_NULL_HANDLE, pool_ = VK_NULL_HANDLE, layout_ = VK_NULL_HANDLE;
  setLayout_ = VK_NULL_HANDLE;
}

void ComputeProgram::record(VkCommandBuffer cb, const void* push, uint32_t groupsX,
                            uint32_t groupsY, uint32_t groupsZ) {
  vkCmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline_);
  vkCmdBindDescriptorSets(cb, VK_PIPELINE_BIND_POINT_COMPUTE, layout_, 0, 1, &set_, 0, nullptr);
  if (pushBytes_) vkCmdPushConstants(cb, layout_, VK_SHADER_STAGE_COMPUTE_BIT, 0, pushBytes_, push);
  vkCmdDispatch(cb, groupsX, groupsY, groupsZ);
}

}  // namespace rawvk
