#include "ommx/vkutil/compute.h"

#include <map>

#include "descriptor_sets.h"
#include "rawvk/basics.h"
#include "specialization.h"

namespace ommx::vk {
struct ComputePipeline::Objects {
  Context* context = nullptr;
  VkDevice device = VK_NULL_HANDLE;
  VkShaderModule module = VK_NULL_HANDLE;
  DescriptorLayouts setLayouts;
  VkPipelineLayout layout = VK_NULL_HANDLE;
  VkPipeline pipeline = VK_NULL_HANDLE;
  uint32_t pushConstantSize = 0;
  ~Objects() {
    if (pipeline) vkDestroyPipeline(device, pipeline, nullptr);
    if (layout) vkDestroyPipelineLayout(device, layout, nullptr);
    destroySetLayouts(device, setLayouts);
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
  if (Status s = createSetLayouts(dev, d.bindings, VK_SHADER_STAGE_COMPUTE_BIT, o.setLayouts); !s)
    return s;
  o.pushConstantSize = uint32_t(d.pushConstants.size());
  if (VkResult r = rawvk::createPipelineLayout(dev, o.setLayouts.sets, VK_SHADER_STAGE_COMPUTE_BIT,
                                               o.pushConstantSize, &o.layout);
      r != VK_SUCCESS)
    return vkError("vkCreatePipelineLayout", r);

  const Specialization spec(d.specialization);
  VkComputePipelineCreateInfo cpci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  cpci.stage.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
  cpci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  cpci.stage.module = o.module;
  cpci.stage.pName = d.entryPoint;
  cpci.stage.pSpecializationInfo = spec.info();
  cpci.layout = o.layout;
  if (VkResult r = vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &cpci, nullptr, &o.pipeline);
      r != VK_SUCCESS)
    return vkError("vkCreateComputePipelines", r);
  return p;
}

Status ComputePipeline::dispatch(const ComputeDispatch& d) {
  Objects& o = *o_;
  VkDevice dev = o.device;
  const uint32_t setCount = uint32_t(o.setLayouts.sets.size());
  VkDescriptorPool pool = VK_NULL_HANDLE;
  std::vector<VkDescriptorSet> descriptorSets;
  if (Status s = allocateSets(dev, o.setLayouts, d.bindings, pool, descriptorSets); !s) return s;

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
