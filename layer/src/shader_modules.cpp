// Shaders under the extension: every module that may trace is lowered when
// the driver first sees it (vkCreateShaderModule, a stage's inline
// VkShaderModuleCreateInfo, vkCreateShadersEXT), in the pass's layer mode:
// the lookup reads the device's registry at an address baked into the
// module, so no descriptor of the application's changes. A module the pass
// refuses never reaches the driver half-lowered: the pipeline or shader
// object made from it fails, with the pass's message.
#include <cstring>
#include <optional>

#include "chain_edit.h"
#include "layer.h"
#include "ommx/passes/lower_ray_queries.h"
#include "shaders/kPlaceholderSpv.h"

namespace ommx::layer {
namespace {}  // namespace

bool declaresRayTracing(std::span<const uint32_t> words) {
  // A malformed capability section is not ray tracing, and the pass will
  // say what is wrong.
  return scanCapabilities(words).rayTracing;
}

ValidationOptions validationRules(const VkDeviceCreateInfo& info, uint32_t apiVersion) {
  ValidationOptions v;
  const uint32_t minor =
      VK_API_VERSION_MAJOR(apiVersion) > 1 ? 3 : VK_API_VERSION_MINOR(apiVersion);
  v.targetEnv = minor >= 3   ? TargetEnv::kVulkan1_3
                : minor == 2 ? TargetEnv::kVulkan1_2
                             : TargetEnv::kVulkan1_1;
  v.relaxBlockLayout = minor >= 1;  // core since 1.1 (VK_KHR_relaxed_block_layout)
  for (uint32_t i = 0; i < info.enabledExtensionCount; ++i)
    if (std::strcmp(info.ppEnabledExtensionNames[i], VK_KHR_RELAXED_BLOCK_LAYOUT_EXTENSION_NAME) ==
        0)
      v.relaxBlockLayout = true;
  for (auto* s = static_cast<const VkBaseInStructure*>(info.pNext); s; s = s->pNext) {
    switch (s->sType) {
      case VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES: {
        auto* f = reinterpret_cast<const VkPhysicalDeviceVulkan12Features*>(s);
        v.scalarBlockLayout |= f->scalarBlockLayout == VK_TRUE;
        v.uniformBufferStandardLayout |= f->uniformBufferStandardLayout == VK_TRUE;
        break;
      }
      case VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SCALAR_BLOCK_LAYOUT_FEATURES:
        v.scalarBlockLayout |= reinterpret_cast<const VkPhysicalDeviceScalarBlockLayoutFeatures*>(s)
                                   ->scalarBlockLayout == VK_TRUE;
        break;
      case VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_UNIFORM_BUFFER_STANDARD_LAYOUT_FEATURES:
        v.uniformBufferStandardLayout |=
            reinterpret_cast<const VkPhysicalDeviceUniformBufferStandardLayoutFeatures*>(s)
                ->uniformBufferStandardLayout == VK_TRUE;
        break;
      case VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES:
        v.allowLocalSizeId |=
            reinterpret_cast<const VkPhysicalDeviceVulkan13Features*>(s)->maintenance4 == VK_TRUE;
        break;
      case VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_4_FEATURES:
        v.allowLocalSizeId |=
            reinterpret_cast<const VkPhysicalDeviceMaintenance4Features*>(s)->maintenance4 ==
            VK_TRUE;
        break;
      case VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_WORKGROUP_MEMORY_EXPLICIT_LAYOUT_FEATURES_KHR:
        v.workgroupScalarBlockLayout |=
            reinterpret_cast<const VkPhysicalDeviceWorkgroupMemoryExplicitLayoutFeaturesKHR*>(s)
                ->workgroupMemoryExplicitLayoutScalarBlockLayout == VK_TRUE;
        break;
      default:
        break;
    }
  }
  return v;
}

namespace {

const RayQueryLowering& lowering() {
  static const RayQueryLowering pass;  // parses the helper library once
  return pass;
}

// The SPIR-V words to give the driver for `code`: the lowered module,
// nothing (the module does not trace: pass it through) or an error.
struct Lowered {
  std::vector<uint32_t> words;
  bool changed = false;
  std::string error;
  std::vector<std::string> notes;  // LoweringResult::notes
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
  options.backend = RegistryBackend{d.registry.buffer.address};
  options.validation = d.validation;
  auto r = lowering().run(words, options);
  if (!r) {
    out.error = r.message();
    return out;
  }
  out.words = std::move(r->spirv);
  out.notes = std::move(r->notes);
  out.changed = true;
  return out;
}

// What the application should know of a lowering that succeeded (its
// validation skipped, and why): information, never a failure.
void reportNotes(DeviceData& d, const std::string& where, const std::vector<std::string>& notes) {
  for (const std::string& n : notes)
    reportFor(d, where + ": " + n, VK_DEBUG_UTILS_MESSAGE_SEVERITY_INFO_BIT_EXT);
}

// A placeholder for the driver, where the module the application gave must
// not reach it: `module` is the application's handle.
VkResult createPlaceholder(DeviceData& d, const VkShaderModuleCreateInfo* info,
                           const VkAllocationCallbacks* allocator, VkShaderModule* module) {
  VkShaderModuleCreateInfo placeholder = *info;
  placeholder.pCode = kPlaceholderSpv;
  placeholder.codeSize = sizeof(kPlaceholderSpv);
  return d.vk.CreateShaderModule(d.device, &placeholder, allocator, module);
}

}  // namespace

VKAPI_ATTR VkResult VKAPI_CALL CreateShaderModule(VkDevice device,
                                                  const VkShaderModuleCreateInfo* info,
                                                  const VkAllocationCallbacks* allocator,
                                                  VkShaderModule* module) {
  DeviceData& d = *deviceData(device);
  const std::span<const uint32_t> words(info->pCode, info->codeSize / 4);
  if (declaresRayTracing(words)) {
    // A ray-tracing stage is lowered with the rest of its pipeline
    // (ray_tracing_pipelines.cpp), from the words kept here; the driver
    // never builds a pipeline from this handle.
    VkResult r = createPlaceholder(d, info, allocator, module);
    if (r == VK_SUCCESS) {
      std::lock_guard lock(d.mutex);
      d.rayTracingModules[*module].assign(words.begin(), words.end());
    }
    return r;
  }
  Lowered l = lower(d, info->pCode, info->codeSize);
  reportNotes(d, "vkCreateShaderModule", l.notes);
  if (!l.error.empty()) {
    // A valid handle the application may destroy; pipelines made from it
    // fail (StageLowering). The driver gets a placeholder, not the module it
    // cannot run.
    VkResult r = createPlaceholder(d, info, allocator, module);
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
    d.rayTracingModules.erase(module);
  }
  d.vk.DestroyShaderModule(device, module, allocator);
}

namespace {

// A pipeline's stages, lowered where they carry their module inline: the
// driver gets copies of the stages whose chain holds a copy of the
// application's VkShaderModuleCreateInfo naming the lowered words
// (chain_edit.h); what the application passed is never written.
class StageLowering {
 public:
  StageLowering(DeviceData& d, const char* command) : d_(d), command_(command) {}

  // The stages for the driver (`stages` itself when none carries a module
  // inline that lowering changes), or null when a stage cannot be lowered
  // (the message reported).
  const VkPipelineShaderStageCreateInfo* lowerStages(uint32_t count,
                                                     const VkPipelineShaderStageCreateInfo* stages,
                                                     uint32_t index) {
    std::vector<VkPipelineShaderStageCreateInfo>* copy = nullptr;
    for (uint32_t s = 0; s < count; ++s) {
      const std::string where = std::string(command_) + ": pCreateInfos[" + std::to_string(index) +
                                "].pStages[" + std::to_string(s) + "]";
      if (stages[s].module != VK_NULL_HANDLE) {
        std::lock_guard lock(d_.mutex);
        auto it = d_.unlowerable.find(stages[s].module);
        if (it != d_.unlowerable.end()) return fail(where + ": " + it->second);
        // Its driver handle is a placeholder (lowered with ray tracing
        // pipelines only).
        if (d_.rayTracingModules.count(stages[s].module))
          return fail(where +
                      ": a module that declares RayTracingKHR is supported by the ommx layer in "
                      "ray tracing pipelines only");
        continue;
      }
      // No module at all (a library or identifier stage): nothing to lower.
      const auto* inline_ = findInChain<VkShaderModuleCreateInfo>(
          stages[s].pNext, VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO);
      if (!inline_) continue;
      const void* code = inline_->pCode;
      size_t size = inline_->codeSize;
      if (!lowerCode(code, size, where)) return nullptr;
      if (code == inline_->pCode) continue;
      if (!copy) {
        stageCopies_.push_back(
            std::make_unique<std::vector<VkPipelineShaderStageCreateInfo>>(stages, stages + count));
        copy = stageCopies_.back().get();
      }
      edits_.push_back(std::make_unique<ChainEdit>(
          stages[s].pNext,
          std::initializer_list<VkStructureType>{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO}));
      auto* info = edits_.back()->find<VkShaderModuleCreateInfo>(
          VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO);
      info->pCode = static_cast<const uint32_t*>(code);
      info->codeSize = size;
      (*copy)[s].pNext = edits_.back()->head();
    }
    return copy ? copy->data() : stages;
  }

  bool lowerCode(const void*& code, size_t& size, const std::string& where) {
    Lowered l = lower(d_, static_cast<const uint32_t*>(code), size);
    reportNotes(d_, where, l.notes);
    if (!l.error.empty()) {
      fail(where + ": " + l.error);
      return false;
    }
    if (!l.changed) return true;
    owned_.push_back(std::move(l.words));
    code = owned_.back().data();
    size = owned_.back().size() * 4;
    return true;
  }

 private:
  std::nullptr_t fail(const std::string& message) {
    reportFor(d_, message);
    return nullptr;
  }

  DeviceData& d_;
  const char* command_;
  std::vector<std::vector<uint32_t>> owned_;
  std::vector<std::unique_ptr<std::vector<VkPipelineShaderStageCreateInfo>>> stageCopies_;
  std::vector<std::unique_ptr<ChainEdit>> edits_;
};

VkResult refusePipelines(uint32_t count, VkPipeline* pipelines) {
  for (uint32_t i = 0; i < count; ++i) pipelines[i] = VK_NULL_HANDLE;
  return VK_ERROR_UNKNOWN;
}

}  // namespace

VKAPI_ATTR VkResult VKAPI_CALL CreateComputePipelines(VkDevice device, VkPipelineCache cache,
                                                      uint32_t count,
                                                      const VkComputePipelineCreateInfo* infos,
                                                      const VkAllocationCallbacks* allocator,
                                                      VkPipeline* pipelines) {
  DeviceData& d = *deviceData(device);
  StageLowering lowering(d, "vkCreateComputePipelines");
  std::vector<VkComputePipelineCreateInfo> driverInfos(infos, infos + count);
  for (uint32_t i = 0; i < count; ++i) {
    const VkPipelineShaderStageCreateInfo* stage = lowering.lowerStages(1, &infos[i].stage, i);
    if (!stage) return refusePipelines(count, pipelines);
    driverInfos[i].stage = *stage;
  }
  return d.vk.CreateComputePipelines(device, cache, count, driverInfos.data(), allocator,
                                     pipelines);
}

VKAPI_ATTR VkResult VKAPI_CALL CreateGraphicsPipelines(VkDevice device, VkPipelineCache cache,
                                                       uint32_t count,
                                                       const VkGraphicsPipelineCreateInfo* infos,
                                                       const VkAllocationCallbacks* allocator,
                                                       VkPipeline* pipelines) {
  DeviceData& d = *deviceData(device);
  StageLowering lowering(d, "vkCreateGraphicsPipelines");
  std::vector<VkGraphicsPipelineCreateInfo> driverInfos(infos, infos + count);
  for (uint32_t i = 0; i < count; ++i) {
    driverInfos[i].pStages = lowering.lowerStages(infos[i].stageCount, infos[i].pStages, i);
    if (!driverInfos[i].pStages && infos[i].stageCount) return refusePipelines(count, pipelines);
  }
  return d.vk.CreateGraphicsPipelines(device, cache, count, driverInfos.data(), allocator,
                                      pipelines);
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

}  // namespace ommx::layer
