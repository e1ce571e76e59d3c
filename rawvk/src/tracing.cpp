#include "rawvk/tracing.h"

#include <cstring>

namespace rawvk {
namespace {
constexpr VkShaderStageFlags kTracingStages =
    VK_SHADER_STAGE_RAYGEN_BIT_KHR | VK_SHADER_STAGE_MISS_BIT_KHR |
    VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR | VK_SHADER_STAGE_ANY_HIT_BIT_KHR |
    VK_SHADER_STAGE_INTERSECTION_BIT_KHR;

VkDeviceSize alignUp(VkDeviceSize v, VkDeviceSize a) { return (v + a - 1) / a * a; }

Device& withTracing(Device& device) {
  if (!device.CreateRayTracingPipelinesKHR)
    throw Error("the device was created without DeviceOptions::rayTracingPipeline");
  return device;
}
}  // namespace

TracingProgram::TracingProgram(Device& device, const TracingDesc& desc)
    : Program(withTracing(device), desc.bindings, kTracingStages, desc.pushConstantBytes,
              VK_PIPELINE_BIND_POINT_RAY_TRACING_KHR) {
  VkDevice dev = device_.device;

  std::vector<VkShaderModule> modules;
  std::vector<VkPipelineShaderStageCreateInfo> stages;
  for (const TracingStage& s : desc.stages) {
    VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    mi.codeSize = s.spirv.size_bytes();
    mi.pCode = s.spirv.data();
    VkShaderModule m = VK_NULL_HANDLE;
    const VkResult r = vkCreateShaderModule(dev, &mi, nullptr, &m);
    if (r != VK_SUCCESS) {
      for (VkShaderModule k : modules) vkDestroyShaderModule(dev, k, nullptr);
      check(r, "vkCreateShaderModule");
    }
    modules.push_back(m);
    VkPipelineShaderStageCreateInfo st{VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    st.stage = s.stage;
    st.module = m;
    st.pName = "main";
    stages.push_back(st);
  }
  VkRayTracingPipelineCreateInfoKHR ci{VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR};
  ci.flags = desc.flags;
  ci.stageCount = uint32_t(stages.size());
  ci.pStages = stages.data();
  ci.groupCount = uint32_t(desc.groups.size());
  ci.pGroups = desc.groups.data();
  ci.maxPipelineRayRecursionDepth = 1;
  ci.layout = layout_;
  const VkResult r = device_.CreateRayTracingPipelinesKHR(dev, VK_NULL_HANDLE, VK_NULL_HANDLE, 1,
                                                          &ci, nullptr, &pipeline_);
  for (VkShaderModule m : modules) vkDestroyShaderModule(dev, m, nullptr);
  check(r, "vkCreateRayTracingPipelinesKHR");

  // The table: raygen, then the miss records, then the hit records, each
  // region base-aligned, records handle-aligned.
  const auto& p = device_.rayTracingProperties;
  const VkDeviceSize handle = p.shaderGroupHandleSize;
  const VkDeviceSize stride = alignUp(handle, p.shaderGroupHandleAlignment);
  const VkDeviceSize base = p.shaderGroupBaseAlignment;
  const VkDeviceSize missAt = alignUp(stride, base);
  const VkDeviceSize hitAt = missAt + alignUp(stride * desc.missGroups.size(), base);
  const VkDeviceSize size = hitAt + stride * desc.hitGroups.size();
  std::vector<uint8_t> handles(handle * desc.groups.size());
  check(device_.GetRayTracingShaderGroupHandlesKHR(dev, pipeline_, 0, uint32_t(desc.groups.size()),
                                                   handles.size(), handles.data()),
        "vkGetRayTracingShaderGroupHandlesKHR");
  sbt_ = device_.buffer(size + base, VK_BUFFER_USAGE_SHADER_BINDING_TABLE_BIT_KHR,
                        "shader binding table");
  const VkDeviceAddress start = alignUp(sbt_->address, base);
  uint8_t* bytes = static_cast<uint8_t*>(sbt_->mapped) + (start - sbt_->address);
  auto put = [&](VkDeviceSize at, uint32_t group) {
    std::memcpy(bytes + at, handles.data() + handle * group, handle);
  };
  put(0, desc.raygenGroup);
  for (size_t i = 0; i < desc.missGroups.size(); ++i) put(missAt + stride * i, desc.missGroups[i]);
  for (size_t i = 0; i < desc.hitGroups.size(); ++i) put(hitAt + stride * i, desc.hitGroups[i]);
  raygen_ = {start, stride, stride};
  miss_ = {start + missAt, stride, stride * desc.missGroups.size()};
  hit_ = {start + hitAt, stride, stride * desc.hitGroups.size()};
}

TracingProgram::~TracingProgram() {
  if (sbt_) device_.release(sbt_);
}

void TracingProgram::record(VkCommandBuffer cb, const void* push, uint32_t width) {
  bind(cb, push);
  device_.CmdTraceRaysKHR(cb, &raygen_, &miss_, &hit_, &callable_, width, 1, 1);
}

}  // namespace rawvk
