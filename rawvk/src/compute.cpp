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
    : Program(device, bindings, VK_SHADER_STAGE_COMPUTE_BIT, pushConstantBytes,
              VK_PIPELINE_BIND_POINT_COMPUTE) {
  VkDevice dev = device_.device;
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
  check(r, "vkCreateComputePipelines");
}

void ComputeProgram::record(VkCommandBuffer cb, const void* push, uint32_t groupsX,
                            uint32_t groupsY, uint32_t groupsZ) {
  bind(cb, push);
  vkCmdDispatch(cb, groupsX, groupsY, groupsZ);
}

}  // namespace rawvk
