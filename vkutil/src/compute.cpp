#include "ommx/vkutil/compute.h"

#include <map>

namespace ommx::vk {
struct ComputePipeline::Objects {
  Context* context = nullptr;
  VkDevice device = VK_NULL_HANDLE;
  VkShaderModule module = VK_NULL_HANDLE;
  std::vector<VkDescriptorSetLayout> setLayouts;
  VkPipelineLayout layout = VK_NULL_HANDLE;
  VkPipeline pipeline = VK_NULL_HANDLE;
  std::map<VkDescriptorType, uint32_t> typeCounts;
  uint32_t pushConstantSize = 0;
  ~Objects() {
    if (pipeline) vkDestroyPipeline(device, pipeline, nullptr);
    if (layout) vkDestroyPipelineLayout(device, layout, nullptr);
    for (auto l : setLayouts) vkDestroyDescriptorSetLayout(device, l, nullptr);
    if (module) vkDestroyShaderModule(device, module, nullptr);
  }
};

ComputePipeline::ComputePipeline() = default;
ComputePipeline::ComputePipeline(ComputePipeline&&) noexcept = default;
ComputePipeline& ComputePipeline::operator=(ComputePipeline&&) noexcept = default;
ComputePipeline::~ComputePipeline() = default;

Result<ComputePipeline> ComputePipeline::create(Context& ctx, const ComputeDispatch& d) {
  ComputePipeline p;
  p.o_ = std::make_unique<Objects>();
  Objects& o = *p.o_;
  o.context = &ctx;
  o.device = ctx.device();
  VkDevice dev = o.device;

  VkShaderModuleCreateInfo smci{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  smci.codeSize = d.spirv.size_bytes();
  smci.pCode = d.spirv.data();
  if (VkResult r = vkCreateShaderModule(dev, &smci, nullptr, &o.module); r != VK_SUCCESS)
    return vkError("vkCreateShaderModule", r);

  // One descriptor set layout per set number up to the highest used.
  std::map<uint32_t, std::vector<VkDescriptorSetLayoutBinding>> sets;
  uint32_t setCount = 0;
  for (const DescriptorBinding& b : d.bindings) {
    sets[b.set].push_back({b.binding, b.type, 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr});
    setCount = std::max(setCount, b.set + 1);
    ++o.typeCounts[b.type];
  }
  for (uint32_t s = 0; s < setCount; ++s) {
    VkDescriptorSetLayoutCreateInfo lci{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    lci.bindingCount = uint32_t(sets[s].size());
    lci.pBindings = sets[s].data();
    VkDescriptorSetLayout l;
    if (VkResult r = vkCreateDescriptorSetLayout(dev, &lci, nullptr, &l); r != VK_SUCCESS)
      return vkError("vkCreateDescriptorSetLayout", r);
    o.setLayouts.push_back(l);
  }
  o.pushConstantSize = uint32_t(d.pushConstants.size());
  VkPushConstantRange pcr{VK_SHADER_STAGE_COMPUTE_BIT, 0, o.pushConstantSize};
  VkPipelineLayoutCreateInfo plci{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  plci.setLayoutCount = uint32_t(o.setLayouts.size());
  plci.pSetLayouts = o.setLayouts.data();
  plci.pushConstantRangeCount = o.pushConstantSize ? 1 : 0;
  plci.pPushConstantRanges = &pcr;
  if (VkResult r = vkCreatePipelineLayout(dev, &plci, nullptr, &o.layout); r != VK_SUCCESS)
    return vkError("vkCreatePipelineLayout", r);

  std::vector<VkSpecializationMapEntry> entries;
  std::vector<uint32_t> values;
  for (size_t i = 0; i < d.specialization.size(); ++i) {
    entries.push_back({d.specialization[i].constantId, uint32_t(i * 4), 4});
    values.push_back(d.specialization[i].value);
  }
  VkSpecializationInfo spec{uint32_t(entries.size()), entries.data(), values.size() * 4,
                            values.data()};
  VkComputePipelineCreateInfo cpci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  cpci.stage.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
  cpci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  cpci.stage.module = o.module;
  cpci.stage.pName = d.entryPoint;
  cpci.stage.pSpecializationInfo = entries.empty() ? nullptr : &spec;
  cpci.layout = o.layout;
  if (VkResult r = vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &cpci, nullptr, &o.pipeline);
      r != VK_SUCCESS)
    return vkError("vkCreateComputePipelines", r);
  return p;
}

Status ComputePipeline::dispatch(const ComputeDispatch& d) {
  Objects& o = *o_;
  VkDevice dev = o.device;
  const uint32_t setCount = uint32_t(o.setLayouts.size());
  VkDescriptorPool pool = VK_NULL_HANDLE;
  std::vector<VkDescriptorSet> descriptorSets(setCount);
  if (setCount) {
    std::vector<VkDescriptorPoolSize> sizes;
    for (auto [t, n] : o.typeCounts) sizes.push_back({t, n});
    VkDescriptorPoolCreateInfo dpci{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    dpci.maxSets = setCount;
    dpci.poolSizeCount = uint32_t(sizes.size());
    dpci.pPoolSizes = sizes.data();
    if (VkResult r = vkCreateDescriptorPool(dev, &dpci, nullptr, &pool); r != VK_SUCCESS)
      return vkError("vkCreateDescriptorPool", r);
    VkDescriptorSetAllocateInfo dsai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    dsai.descriptorPool = pool;
    dsai.descriptorSetCount = setCount;
    dsai.pSetLayouts = o.setLayouts.data();
    if (VkResult r = vkAllocateDescriptorSets(dev, &dsai, descriptorSets.data()); r != VK_SUCCESS) {
      vkDestroyDescriptorPool(dev, pool, nullptr);
      return vkError("vkAllocateDescriptorSets", r);
    }
    std::vector<VkDescriptorBufferInfo> bufferInfos(d.bindings.size());
    std::vector<VkWriteDescriptorSetAccelerationStructureKHR> asInfos(d.bindings.size());
    std::vector<VkDescriptorImageInfo> imageInfos(d.bindings.size());
    std::vector<VkWriteDescriptorSet> writes;
    for (size_t i = 0; i < d.bindings.size(); ++i) {
      const DescriptorBinding& b = d.bindings[i];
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
  }

  Status s = o.context->submitAndWait([&](VkCommandBuffer cmd) {
    vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, o.pipeline);
    if (setCount)
      vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, o.layout, 0, setCount,
                              descriptorSets.data(), 0, nullptr);
    if (!d.pushConstants.empty())
      vkCmdPushConstants(cmd, o.layout, VK_SHADER_STAGE_COMPUTE_BIT, 0,
                         uint32_t(d.pushConstants.size()), d.pushConstants.data());
    vkCmdDispatch(cmd, d.groupCountX, d.groupCountY, d.groupCountZ);
    // Make the shader's writes visible to the host that maps the buffers.
    VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT;
    mb.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0,
                         1, &mb, 0, nullptr, 0, nullptr);
  });
  if (pool) vkDestroyDescriptorPool(dev, pool, nullptr);
  return s;
}

Status runCompute(Context& ctx, const ComputeDispatch& d) {
  Result<ComputePipeline> p = ComputePipeline::create(ctx, d);
  if (!p) return p.status();
  return p->dispatch(d);
}

}  // namespace ommx::vk
