// From VkRayTracingPipelineCreateInfoKHR to RayTracingPipelineInput: the
// application's create info, its modules resolved to SPIR-V and its libraries
// to what their lowering returned.
#include <string>

#include "ommx/core/vk_maintenance5.h"
#include "ommx/passes/lower_ray_tracing.h"

namespace ommx {

namespace {

// The first structure of `type` in a pNext chain, or null.
const VkBaseInStructure* find(const void* chain, VkStructureType type) {
  for (auto* s = static_cast<const VkBaseInStructure*>(chain); s; s = s->pNext)
    if (s->sType == type) return s;
  return nullptr;
}

}  // namespace

Result<RayTracingPipelineInput> rayTracingPipelineInput(
    const VkRayTracingPipelineCreateInfoKHR& info, const RayTracingCreateInfoSources& sources) {
  RayTracingPipelineInput in;
  in.flags = info.flags;
  if (auto* f2 = find(info.pNext, vk5::kStructureTypePipelineCreateFlags2CreateInfo))
    in.flags = reinterpret_cast<const vk5::PipelineCreateFlags2CreateInfo*>(f2)->flags;
  if (info.stageCount && !info.pStages) return Status::error("error: pStages is null");
  for (uint32_t i = 0; i < info.stageCount; ++i) {
    const VkPipelineShaderStageCreateInfo& st = info.pStages[i];
    const std::string at = "error: pStages[" + std::to_string(i) + "]: ";
    std::span<const uint32_t> spirv;
    if (st.module != VK_NULL_HANDLE) {
      if (!sources.spirvOf)
        return Status::error(at + "names a VkShaderModule but no spirvOf was given");
      spirv = sources.spirvOf(st.module);
      if (spirv.empty()) return Status::error(at + "spirvOf knows no SPIR-V for its module");
    } else if (auto* m = find(st.pNext, VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO)) {
      auto* mci = reinterpret_cast<const VkShaderModuleCreateInfo*>(m);
      if (!mci->pCode || mci->codeSize % 4)
        return Status::error(at + "its VkShaderModuleCreateInfo has no whole SPIR-V words");
      spirv = std::span<const uint32_t>(mci->pCode, mci->codeSize / 4);
    } else {
      return Status::error(at + "neither a module nor a chained VkShaderModuleCreateInfo");
    }
    // pName, pSpecializationInfo and flags stay the application's: the
    // lowered module keeps every entry point, its name and its spec constants.
    in.stages.push_back({st.stage, spirv});
  }
  if (info.groupCount && !info.pGroups) return Status::error("error: pGroups is null");
  in.groups.assign(info.pGroups, info.pGroups + info.groupCount);
  if (info.pLibraryInfo)
    for (uint32_t i = 0; i < info.pLibraryInfo->libraryCount; ++i) {
      std::optional<RayTracingPipelineInput::Library> l;
      if (sources.libraryOf) l = sources.libraryOf(info.pLibraryInfo->pLibraries[i]);
      if (!l)
        return Status::error(
            "error: pLibraryInfo->pLibraries[" + std::to_string(i) +
            "] was not created through lowerPipeline (its table binding is unknown)");
      in.libraries.push_back(*l);
    }
  return in;
}

}  // namespace ommx
