// Ray tracing pipelines under the extension: the stages of a pipeline are
// lowered together (ommx::RayTracingLowering in layer mode: prologues in
// any-hit and intersection shaders, an any-hit supplied to triangle hit
// groups without one, traced flags carried past the driver, custom-index
// reads given the application's value), from the SPIR-V the layer kept when
// each module was created. The driver gets modules of the lowered words for
// the duration of the call; group count and order, and so the shader group
// handles and SBT layout, stay the application's.
#include <cstring>

#include "chain_edit.h"
#include "layer.h"
#include "ommx/core/vk_maintenance5.h"
#include "ommx/passes/lower_ray_tracing.h"

namespace ommx::layer {
namespace {

const RayTracingLowering& rtLowering() {
  static const RayTracingLowering pass;  // parses its helpers once
  return pass;
}

// Driver modules made for one call and destroyed after it.
struct TemporaryModules {
  DeviceData& d;
  std::vector<VkShaderModule> modules;
  ~TemporaryModules() {
    for (VkShaderModule m : modules) d.vk.DestroyShaderModule(d.device, m, nullptr);
  }
  VkShaderModule create(const std::vector<uint32_t>& words) {
    VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    mi.codeSize = words.size() * 4;
    mi.pCode = words.data();
    VkShaderModule m = VK_NULL_HANDLE;
    if (d.vk.CreateShaderModule(d.device, &mi, nullptr, &m) != VK_SUCCESS) return VK_NULL_HANDLE;
    modules.push_back(m);
    return m;
  }
};

// What the driver gets for one create info.
struct DriverPipeline {
  VkRayTracingPipelineCreateInfoKHR info;
  std::vector<VkPipelineShaderStageCreateInfo> stages;
  std::vector<VkRayTracingShaderGroupCreateInfoKHR> groups;
  bool library = false, micromapsEnabled = true;
  // The stages' chains without their inline modules, and the create info's
  // with the micromap bit taken out of a chained
  // VkPipelineCreateFlags2CreateInfoKHR (chain_edit.h).
  std::vector<std::unique_ptr<ChainEdit>> chains;
};

// Lowers pCreateInfos[index]; the error names the create info and member.
Result<DriverPipeline> lowerCreateInfo(DeviceData& d, const VkRayTracingPipelineCreateInfoKHR& app,
                                       uint32_t index, TemporaryModules& temporaries) {
  const std::string at =
      "vkCreateRayTracingPipelinesKHR: pCreateInfos[" + std::to_string(index) + "]: ";
  RayTracingCreateInfoSources sources;
  sources.spirvOf = [&](VkShaderModule m) -> std::span<const uint32_t> {
    std::lock_guard lock(d.mutex);
    auto it = d.rayTracingModules.find(m);
    return it == d.rayTracingModules.end() ? std::span<const uint32_t>() : it->second;
  };
  sources.libraryOf = [&](VkPipeline p) -> std::optional<RayTracingPipelineInput::Library> {
    std::lock_guard lock(d.mutex);
    auto it = d.rayTracingLibraries.find(p);
    if (it == d.rayTracingLibraries.end()) return std::nullopt;
    RayTracingPipelineInput::Library l;
    l.micromapsEnabled = it->second;
    l.backend = RegistryBackend{d.registry.buffer.address};  // the layer lowers in layer mode only
    return l;
  };
  auto input = rayTracingPipelineInput(app, sources);
  if (!input) return Status::error(at + input.message());
  input->backend = RegistryBackend{d.registry.buffer.address};
  input->validation = d.validation;
  auto lowered = rtLowering().lowerPipeline(*input);
  if (!lowered) return Status::error(at + lowered.message());
  for (const std::string& n : lowered->notes)
    reportFor(d, at + n, VK_DEBUG_UTILS_MESSAGE_SEVERITY_INFO_BIT_EXT);

  DriverPipeline out{app, {}, lowered->groups, false, lowered->micromapsEnabled};
  for (size_t s = 0; s < lowered->stages.size(); ++s) {
    const VkShaderModule m = temporaries.create(lowered->stages[s].spirv);
    if (!m)
      return Status::error(at + "the driver refused the lowered module of stage " +
                           std::to_string(s));
    VkPipelineShaderStageCreateInfo st{VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    if (s < app.stageCount) {
      // pName, flags, specialization and the rest of the chain stay the
      // application's; an inline VkShaderModuleCreateInfo gives way to the
      // lowered module.
      st = app.pStages[s];
      if (st.module == VK_NULL_HANDLE) {
        out.chains.push_back(std::make_unique<ChainEdit>(
            st.pNext,
            std::initializer_list<VkStructureType>{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO}));
        out.chains.back()->remove(VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO);
        st.pNext = out.chains.back()->head();
      }
    } else {
      st.pName = "main";
    }
    st.stage = lowered->stages[s].stage;
    st.module = m;
    out.stages.push_back(st);
  }
  // The driver's flags where the application gave them: the chained 64-bit
  // flags replace the create info's, which then only lose the micromap bit.
  out.chains.push_back(std::make_unique<ChainEdit>(
      app.pNext,
      std::initializer_list<VkStructureType>{vk5::kStructureTypePipelineCreateFlags2CreateInfo}));
  if (auto* flags2 = out.chains.back()->find<vk5::PipelineCreateFlags2CreateInfo>(
          vk5::kStructureTypePipelineCreateFlags2CreateInfo)) {
    flags2->flags = lowered->flags;
    out.info.pNext = out.chains.back()->head();
    out.info.flags =
        app.flags & ~VkPipelineCreateFlags(vk5::kPipelineCreate2RayTracingOpacityMicromap);
  } else {
    out.info.flags = VkPipelineCreateFlags(lowered->flags);
  }
  out.library = (lowered->flags & VK_PIPELINE_CREATE_LIBRARY_BIT_KHR) != 0;
  return out;
}

}  // namespace

VKAPI_ATTR VkResult VKAPI_CALL CreateRayTracingPipelinesKHR(
    VkDevice device, VkDeferredOperationKHR deferred, VkPipelineCache cache, uint32_t count,
    const VkRayTracingPipelineCreateInfoKHR* infos, const VkAllocationCallbacks* allocator,
    VkPipeline* pipelines) {
  DeviceData& d = *deviceData(device);
  TemporaryModules temporaries{d, {}};
  std::vector<DriverPipeline> lowered;
  lowered.reserve(count);
  for (uint32_t i = 0; i < count; ++i) {
    auto p = lowerCreateInfo(d, infos[i], i, temporaries);
    if (!p) {
      reportFor(d, p.message());
      for (uint32_t k = 0; k < count; ++k) pipelines[k] = VK_NULL_HANDLE;
      return VK_ERROR_UNKNOWN;
    }
    lowered.push_back(std::move(*p));
  }
  std::vector<VkRayTracingPipelineCreateInfoKHR> driverInfos;
  for (DriverPipeline& p : lowered) {
    p.info.stageCount = uint32_t(p.stages.size());
    p.info.pStages = p.stages.data();
    p.info.groupCount = uint32_t(p.groups.size());
    p.info.pGroups = p.groups.data();
    driverInfos.push_back(p.info);
  }
  // Said once per device: on a driver not known to keep unknown ray-flag
  // bits, the traced rays' emulated flags may not reach the stages.
  if (!d.keepsUnknownRayFlagBits && !d.warnedRayFlagBits.exchange(true))
    reportFor(d,
              "VK_LAYER_OMMX_opacity_micromap: ray tracing pipelines carry each traced ray's "
              "Opaque, CullNoOpaque and ForceOpacityMicromap2State flags to the hit, miss and "
              "intersection stages in ray-flag bits 16 and up, and this driver is not known to "
              "keep them: rays traced with those flags may be classified without them (ray "
              "queries are not affected; docs/ray-tracing.md)",
              VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT);
  // Synchronously: the temporary modules must outlive the compilation, so a
  // deferred operation the application asked for completes before return.
  VkResult r = d.vk.CreateRayTracingPipelinesKHR(device, VK_NULL_HANDLE, cache, count,
                                                 driverInfos.data(), allocator, pipelines);
  {
    std::lock_guard lock(d.mutex);
    for (uint32_t i = 0; i < count; ++i)
      if (pipelines[i] && lowered[i].library)
        d.rayTracingLibraries[pipelines[i]] = lowered[i].micromapsEnabled;
  }
  // With a deferred operation, the answer for work done at once.
  return deferred != VK_NULL_HANDLE && r == VK_SUCCESS ? VK_OPERATION_NOT_DEFERRED_KHR : r;
}

VKAPI_ATTR void VKAPI_CALL DestroyPipeline(VkDevice device, VkPipeline pipeline,
                                           const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  {
    std::lock_guard lock(d.mutex);
    d.rayTracingLibraries.erase(pipeline);
  }
  d.vk.DestroyPipeline(device, pipeline, allocator);
}

}  // namespace ommx::layer
