#include "ommx/vkutil/ray_tracing.h"

#include <cstring>
#include <map>

#include "descriptor_sets.h"
#include "rawvk/basics.h"
#include "specialization.h"

namespace ommx::vk {

struct RayTracingPipeline::Objects {
  Context* context = nullptr;
  VkDevice device = VK_NULL_HANDLE;
  std::vector<VkShaderModule> modules;
  DescriptorLayouts setLayouts;
  VkPipelineLayout layout = VK_NULL_HANDLE;
  VkPipeline pipeline = VK_NULL_HANDLE;
  std::vector<VkPipeline> libraries;
  uint32_t pushConstantSize = 0;
  Buffer sbt;
  VkStridedDeviceAddressRegionKHR raygen{}, miss{}, hit{}, callable{};
  ~Objects() {
    if (pipeline) vkDestroyPipeline(device, pipeline, nullptr);
    for (auto l : libraries) vkDestroyPipeline(device, l, nullptr);
    if (layout) vkDestroyPipelineLayout(device, layout, nullptr);
    destroySetLayouts(device, setLayouts);
    for (auto m : modules) vkDestroyShaderModule(device, m, nullptr);
  }
};

RayTracingPipeline::RayTracingPipeline() = default;
RayTracingPipeline::RayTracingPipeline(RayTracingPipeline&&) noexcept = default;
RayTracingPipeline& RayTracingPipeline::operator=(RayTracingPipeline&&) noexcept = default;
RayTracingPipeline::~RayTracingPipeline() = default;

namespace {
constexpr VkShaderStageFlags kAllRayTracingStages =
    VK_SHADER_STAGE_RAYGEN_BIT_KHR | VK_SHADER_STAGE_ANY_HIT_BIT_KHR |
    VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR | VK_SHADER_STAGE_MISS_BIT_KHR |
    VK_SHADER_STAGE_INTERSECTION_BIT_KHR | VK_SHADER_STAGE_CALLABLE_BIT_KHR;

VkDeviceSize alignUp(VkDeviceSize v, VkDeviceSize a) { return (v + a - 1) / a * a; }
}  // namespace

Result<RayTracingPipeline> RayTracingPipeline::create(Context& ctx,
                                                      const RayTracingPipelineDesc& d) {
  if (!ctx.hasRayTracingPipeline())
    return Status::error(
        "the device has no VK_KHR_ray_tracing_pipeline (lavapipe has it from Mesa 25)");
  RayTracingPipeline p;
  p.o_ = std::make_unique<Objects>();
  Objects& o = *p.o_;
  o.context = &ctx;
  o.device = ctx.device();
  VkDevice dev = o.device;

  auto stageInfos = [&](const std::vector<RayTracingStage>& in,
                        std::vector<VkPipelineShaderStageCreateInfo>& out) -> Status {
    for (const RayTracingStage& s : in) {
      VkShaderModuleCreateInfo smci{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
      smci.codeSize = s.spirv.size_bytes();
      smci.pCode = s.spirv.data();
      VkShaderModule m;
      if (VkResult r = vkCreateShaderModule(dev, &smci, nullptr, &m); r != VK_SUCCESS)
        return vkError("vkCreateShaderModule", r);
      o.modules.push_back(m);
      VkPipelineShaderStageCreateInfo st{VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
      st.stage = s.stage;
      st.module = m;
      st.pName = "main";
      out.push_back(st);
    }
    return {};
  };
  std::vector<VkPipelineShaderStageCreateInfo> stages;
  if (Status s = stageInfos(d.stages, stages); !s) return s;
  const Specialization spec(d.specialization);
  for (VkPipelineShaderStageCreateInfo& st : stages) st.pSpecializationInfo = spec.info();

  if (Status s = createSetLayouts(dev, d.bindings, kAllRayTracingStages, o.setLayouts); !s)
    return s;
  o.pushConstantSize = d.pushConstantSize;
  if (VkResult r = rawvk::createPipelineLayout(dev, o.setLayouts.sets, kAllRayTracingStages,
                                               o.pushConstantSize, &o.layout);
      r != VK_SUCCESS)
    return vkError("vkCreatePipelineLayout", r);

  VkRayTracingPipelineInterfaceCreateInfoKHR interface {
    VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_INTERFACE_CREATE_INFO_KHR
  };
  interface.maxPipelineRayPayloadSize = d.maxPayloadSize;
  interface.maxPipelineRayHitAttributeSize = d.maxHitAttributeSize;
  uint32_t groupCount = uint32_t(d.groups.size());
  for (const RayTracingLibraryDesc& l : d.libraries) {
    std::vector<VkPipelineShaderStageCreateInfo> libStages;
    if (Status s = stageInfos(l.stages, libStages); !s) return s;
    VkRayTracingPipelineCreateInfoKHR li{VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR};
    li.flags = l.flags | VK_PIPELINE_CREATE_LIBRARY_BIT_KHR;
    li.stageCount = uint32_t(libStages.size());
    li.pStages = libStages.data();
    li.groupCount = uint32_t(l.groups.size());
    li.pGroups = l.groups.data();
    li.maxPipelineRayRecursionDepth = d.maxRecursionDepth;
    li.pLibraryInterface = &interface;
    li.layout = o.layout;
    VkPipeline lib;
    if (VkResult r = ctx.vkCreateRayTracingPipelinesKHR(dev, VK_NULL_HANDLE, VK_NULL_HANDLE, 1, &li,
                                                        nullptr, &lib);
        r != VK_SUCCESS)
      return vkError("vkCreateRayTracingPipelinesKHR (library)", r);
    o.libraries.push_back(lib);
    groupCount += uint32_t(l.groups.size());
  }
  VkPipelineLibraryCreateInfoKHR libraryInfo{VK_STRUCTURE_TYPE_PIPELINE_LIBRARY_CREATE_INFO_KHR};
  libraryInfo.libraryCount = uint32_t(o.libraries.size());
  libraryInfo.pLibraries = o.libraries.data();

  VkRayTracingPipelineCreateInfoKHR ci{VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR};
  ci.flags = d.flags;
  if (!o.libraries.empty()) {
    ci.pLibraryInfo = &libraryInfo;
    ci.pLibraryInterface = &interface;
  }
  ci.stageCount = uint32_t(stages.size());
  ci.pStages = stages.data();
  ci.groupCount = uint32_t(d.groups.size());
  ci.pGroups = d.groups.data();
  ci.maxPipelineRayRecursionDepth = d.maxRecursionDepth;
  ci.layout = o.layout;
  if (VkResult r = ctx.vkCreateRayTracingPipelinesKHR(dev, VK_NULL_HANDLE, VK_NULL_HANDLE, 1, &ci,
                                                      nullptr, &o.pipeline);
      r != VK_SUCCESS)
    return vkError("vkCreateRayTracingPipelinesKHR", r);

  // The shader binding table: raygen | miss... | hit..., each region aligned.
  const auto& props = ctx.rayTracingProperties();
  const uint32_t handleSize = props.shaderGroupHandleSize;
  std::vector<uint8_t> handles(size_t(handleSize) * groupCount);
  if (VkResult r = ctx.vkGetRayTracingShaderGroupHandlesKHR(dev, o.pipeline, 0, groupCount,
                                                            handles.size(), handles.data());
      r != VK_SUCCESS)
    return vkError("vkGetRayTracingShaderGroupHandlesKHR", r);
  const VkDeviceSize stride = alignUp(handleSize, props.shaderGroupHandleAlignment);
  const VkDeviceSize base = props.shaderGroupBaseAlignment;
  const VkDeviceSize missOffset = alignUp(stride, base);
  const VkDeviceSize hitOffset = alignUp(missOffset + stride * d.missGroups.size(), base);
  const VkDeviceSize total = hitOffset + stride * std::max<size_t>(d.hitGroups.size(), 1);
  auto sbt = ctx.createBuffer(total + base, VK_BUFFER_USAGE_SHADER_BINDING_TABLE_BIT_KHR);
  if (!sbt) return sbt.status();
  o.sbt = std::move(*sbt);
  const VkDeviceAddress start = alignUp(o.sbt.address(), base);
  uint8_t* bytes = o.sbt.as<uint8_t>() + (start - o.sbt.address());
  auto put = [&](VkDeviceSize at, uint32_t group) {
    std::memcpy(bytes + at, handles.data() + size_t(group) * handleSize, handleSize);
  };
  put(0, d.raygenGroup);
  for (size_t i = 0; i < d.missGroups.size(); ++i) put(missOffset + i * stride, d.missGroups[i]);
  for (size_t i = 0; i < d.hitGroups.size(); ++i) put(hitOffset + i * stride, d.hitGroups[i]);
  o.raygen = {start, stride, stride};
  o.miss = {start + missOffset, stride, stride * d.missGroups.size()};
  o.hit = {start + hitOffset, stride, stride * d.hitGroups.size()};
  return p;
}

VkDeviceSize RayTracingPipeline::groupStackSize(uint32_t group,
                                                VkShaderGroupShaderKHR shader) const {
  return o_->context->vkGetRayTracingShaderGroupStackSizeKHR(o_->device, o_->pipeline, group,
                                                             shader);
}

Status RayTracingPipeline::trace(std::span<const DescriptorBinding> bindings,
                                 std::span<const uint8_t> pushConstants, uint32_t width,
                                 uint32_t height) {
  Objects& o = *o_;
  VkDevice dev = o.device;
  const uint32_t setCount = uint32_t(o.setLayouts.sets.size());
  VkDescriptorPool pool = VK_NULL_HANDLE;
  std::vector<VkDescriptorSet> descriptorSets;
  if (Status s = allocateSets(dev, o.setLayouts, bindings, pool, descriptorSets); !s) return s;
  Status s = o.context->submitAndWait([&](VkCommandBuffer cmd) {
    vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_RAY_TRACING_KHR, o.pipeline);
    if (setCount)
      vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_RAY_TRACING_KHR, o.layout, 0, setCount,
                              descriptorSets.data(), 0, nullptr);
    if (!pushConstants.empty())
      vkCmdPushConstants(cmd, o.layout, kAllRayTracingStages, 0, uint32_t(pushConstants.size()),
                         pushConstants.data());
    o.context->vkCmdTraceRaysKHR(cmd, &o.raygen, &o.miss, &o.hit, &o.callable, width, height, 1);
    VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT;
    mb.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_RAY_TRACING_SHADER_BIT_KHR,
                         VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
  });
  if (pool) vkDestroyDescriptorPool(dev, pool, nullptr);
  return s;
}

}  // namespace ommx::vk
