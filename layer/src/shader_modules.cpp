// Shaders under the extension: every module that may trace is lowered when
// the driver first sees it (vkCreateShaderModule, a stage's inline
// VkShaderModuleCreateInfo, vkCreateShadersEXT), in the pass's layer mode:
// the lookup reads the device's registry at an address baked into the
// module, so no descriptor of the application's changes. A module the pass
// refuses never reaches the driver half-lowered: the pipeline or shader
// object made from it fails, with the pass's message.
#include <cstring>
#include <optional>

#include "layer.h"
#include "ommx/passes/lower_opacity_micromap.h"
#include "shaders/kPlaceholderSpv.h"

namespace ommx::layer {
namespace {

const MicromapLowering& lowering() {
  static const MicromapLowering pass;  // parses the helper library once
  return pass;
}

// The SPIR-V words to give the driver for `code`: the lowered module,
// nothing (the module does not trace: pass it through) or an error.
struct Lowered {
  std::vector<uint32_t> words;
  bool changed = false;
  std::string error;
};

Lowered lower(DeviceData& d, const uint32_t* code, size_t bytes) {
  Lowered out;
  const std::span<const uint32_t> words(code, bytes / 4);
  if (!mayNeedMicromapLowering(words)) return out;
  LoweringOptions options;
  // EXT semantics (every ray query sees micromaps) unless the module itself
  // declares the KHR execution mode, whose per-entry-point switch it then
  // gets: the module says what it was written for.
  options.semantics = MicromapSemantics::kAuto;
  options.registryAddress = d.registry.buffer.address;
  auto r = lowering().run(words, options);
  if (!r) {
    out.error = r.message();
    return out;
  }
  out.words = std::move(r->spirv);
  out.changed = true;
  return out;
}

VKAPI_ATTR VkResult VKAPI_CALL CreateShaderModule(VkDevice device,
                                                  const VkShaderModuleCreateInfo* info,
                                                  const VkAllocationCallbacks* allocator,
                                                  VkShaderModule* module) {
  DeviceData& d = *deviceData(device);
  Lowered l = lower(d, info->pCode, info->codeSize);
  if (!l.error.empty()) {
    // A valid handle the application may destroy; pipelines made from it
    // fail (checkStages). The driver gets a placeholder, not the module it
    // cannot run.
    VkShaderModuleCreateInfo placeholder = *info;
    placeholder.pCode = kPlaceholderSpv;
    placeholder.codeSize = sizeof(kPlaceholderSpv);
    VkResult r = d.vk.CreateShaderModule(device, &placeholder, allocator, module);
    if (r == VK_SUCCESS) {
      std::lock_guard lock(d.mutex);
      d.unlowerable[*module] = l.error;
    }
    return r;
  }
  if (!l.changed) return d.vk.CreateShaderModule(device, info, allocator, module);
  VkShaderModuleCreateInfo lowered = *info;
  lowered.pCode = l.words.data();
  lowered.codeSize = l.words.size() * 4;
  return d.vk.CreateShaderModule(device, &lowered, allocator, module);
}

VKAPI_ATTR void VKAPI_CALL DestroyShaderModule(VkDevice device, VkShaderModule module,
                                               const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  {
    std::lock_guard lock(d.mutex);
    d.unlowerable.erase(module);
  }
  d.vk.DestroyShaderModule(device, module, allocator);
}

// A pipeline's stages, lowered where they carry their module inline: the
// application's VkShaderModuleCreateInfo points at the lowered words for
// the driver's call and is put back after it.
class StageLowering {
 public:
  StageLowering(DeviceData& d, const char* command) : d_(d), command_(command) {}
  ~StageLowering() {
    for (auto& [info, code] : restore_) {
      info->pCode = code.first;
      info->codeSize = code.second;
    }
  }

  // False (with the message reported) when a stage cannot be lowered.
  bool lowerStages(uint32_t count, const VkPipelineShaderStageCreateInfo* stages, uint32_t index) {
    for (uint32_t s = 0; s < count; ++s) {
      const std::string where = std::string(command_) + ": pCreateInfos[" + std::to_string(index) +
                                "].pStages[" + std::to_string(s) + "]";
      if (stages[s].module != VK_NULL_HANDLE) {
        std::lock_guard lock(d_.mutex);
        auto it = d_.unlowerable.find(stages[s].module);
        if (it != d_.unlowerable.end()) return fail(where + ": " + it->second);
        continue;
      }
      auto* inline_ = const_cast<VkShaderModuleCreateInfo*>(findInChain<VkShaderModuleCreateInfo>(
          stages[s].pNext, VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO));
      // No module at all (a library or identifier stage): nothing to lower.
      if (inline_ && !lowerInline(*inline_, where)) return false;
    }
    return true;
  }

  bool lowerCode(const void*& code, size_t& size, const std::string& where) {
    Lowered l = lower(d_, static_cast<const uint32_t*>(code), size);
    if (!l.error.empty()) return fail(where + ": " + l.error);
    if (!l.changed) return true;
    owned_.push_back(std::move(l.words));
    code = owned_.back().data();
    size = owned_.back().size() * 4;
    return true;
  }

 private:
  bool lowerInline(VkShaderModuleCreateInfo& info, const std::string& where) {
    const void* code = info.pCode;
    size_t size = info.codeSize;
    if (!lowerCode(code, size, where)) return false;
    if (code == info.pCode) return true;
    restore_.push_back({&info, {info.pCode, info.codeSize}});
    info.pCode = static_cast<const uint32_t*>(code);
    info.codeSize = size;
    return true;
  }

  bool fail(const std::string& message) {
    reportFor(d_, message);
    return false;
  }

  DeviceData& d_;
  const char* command_;
  std::vector<std::vector<uint32_t>> owned_;
  std::vector<std::pair<VkShaderModuleCreateInfo*, std::pair<const uint32_t*, size_t>>> restore_;
};

VkResult refusePipelines(uint32_t count, VkPipeline* pipelines) {
  for (uint32_t i = 0; i < count; ++i) pipelines[i] = VK_NULL_HANDLE;
  return VK_ERROR_UNKNOWN;
}

VKAPI_ATTR VkResult VKAPI_CALL CreateComputePipelines(VkDevice device, VkPipelineCache cache,
                                                      uint32_t count,
                                                      const VkComputePipelineCreateInfo* infos,
                                                      const VkAllocationCallbacks* allocator,
                                                      VkPipeline* pipelines) {
  DeviceData& d = *deviceData(device);
  StageLowering lowering(d, "vkCreateComputePipelines");
  for (uint32_t i = 0; i < count; ++i)
    if (!lowering.lowerStages(1, &infos[i].stage, i)) return refusePipelines(count, pipelines);
  return d.vk.CreateComputePipelines(device, cache, count, infos, allocator, pipelines);
}

VKAPI_ATTR VkResult VKAPI_CALL CreateGraphicsPipelines(VkDevice device, VkPipelineCache cache,
                                                       uint32_t count,
                                                       const VkGraphicsPipelineCreateInfo* infos,
                                                       const VkAllocationCallbacks* allocator,
                                                       VkPipeline* pipelines) {
  DeviceData& d = *deviceData(device);
  StageLowering lowering(d, "vkCreateGraphicsPipelines");
  for (uint32_t i = 0; i < count; ++i)
    if (!lowering.lowerStages(infos[i].stageCount, infos[i].pStages, i))
      return refusePipelines(count, pipelines);
  return d.vk.CreateGraphicsPipelines(device, cache, count, infos, allocator, pipelines);
}

VKAPI_ATTR VkResult VKAPI_CALL CreateRayTracingPipelinesKHR(
    VkDevice device, VkDeferredOperationKHR deferred, VkPipelineCache cache, uint32_t count,
    const VkRayTracingPipelineCreateInfoKHR* infos, const VkAllocationCallbacks* allocator,
    VkPipeline* pipelines) {
  DeviceData& d = *deviceData(device);
  StageLowering lowering(d, "vkCreateRayTracingPipelinesKHR");
  std::vector<VkRayTracingPipelineCreateInfoKHR> driverInfos(infos, infos + count);
  for (uint32_t i = 0; i < count; ++i) {
    // traceRayEXT over micromap geometry needs the any-hit side of the
    // emulation, which the layer does not have yet: a pipeline with hit or
    // miss shaders would run the application's any-hit for every
    // micro-triangle, so it is refused rather than silently wrong. Ray
    // queries in ray-generation (and callable) shaders are lowered.
    for (uint32_t s = 0; s < infos[i].stageCount; ++s)
      if (infos[i].pStages[s].stage &
          (VK_SHADER_STAGE_ANY_HIT_BIT_KHR | VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR |
           VK_SHADER_STAGE_MISS_BIT_KHR | VK_SHADER_STAGE_INTERSECTION_BIT_KHR)) {
        reportFor(d, "vkCreateRayTracingPipelinesKHR: pCreateInfos[" + std::to_string(i) +
                         "].pStages[" + std::to_string(s) +
                         "]: hit, miss and intersection shaders (traceRayEXT through micromap "
                         "geometry) are not emulated by the ommx layer yet; only ray queries are");
        return refusePipelines(count, pipelines);
      }
    if (!lowering.lowerStages(infos[i].stageCount, infos[i].pStages, i))
      return refusePipelines(count, pipelines);
    // The driver has never heard of the bit (the lowered stages do what it asks).
    driverInfos[i].flags &=
        ~VkPipelineCreateFlags(VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT);
  }
  return d.vk.CreateRayTracingPipelinesKHR(device, deferred, cache, count, driverInfos.data(),
                                           allocator, pipelines);
}

VKAPI_ATTR VkResult VKAPI_CALL CreateShadersEXT(VkDevice device, uint32_t count,
                                                const ShaderCreateInfoEXT* infos,
                                                const VkAllocationCallbacks* allocator,
                                                ShaderEXT* shaders) {
  DeviceData& d = *deviceData(device);
  StageLowering lowering(d, "vkCreateShadersEXT");
  std::vector<ShaderCreateInfoEXT> driverInfos(infos, infos + count);
  for (uint32_t i = 0; i < count; ++i) {
    if (infos[i].codeType != kShaderCodeTypeSpirvEXT) continue;
    if (!lowering.lowerCode(driverInfos[i].pCode, driverInfos[i].codeSize,
                            "vkCreateShadersEXT: pCreateInfos[" + std::to_string(i) + "]")) {
      for (uint32_t k = 0; k < count; ++k) shaders[k] = 0;
      return VK_ERROR_UNKNOWN;
    }
  }
  return d.vk.CreateShadersEXT(device, count, driverInfos.data(), allocator, shaders);
}

const Hook kHooks[] = {
    OMMX_HOOK("vkCreateShaderModule", CreateShaderModule),
    OMMX_HOOK("vkDestroyShaderModule", DestroyShaderModule),
    OMMX_HOOK("vkCreateComputePipelines", CreateComputePipelines),
    OMMX_HOOK("vkCreateGraphicsPipelines", CreateGraphicsPipelines),
    OMMX_HOOK("vkCreateRayTracingPipelinesKHR", CreateRayTracingPipelinesKHR),
    OMMX_HOOK("vkCreateShadersEXT", CreateShadersEXT),
};

}  // namespace

PFN_vkVoidFunction shaderModuleHook(const char* name) { return findHook(kHooks, name); }

}  // namespace ommx::layer
