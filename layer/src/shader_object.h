// VK_EXT_shader_object's creation structure, which the Vulkan headers this
// project builds with (1.3.239) predate. Mirrored from the registry so that
// the layer can lower shader objects on drivers that have them (lavapipe).
#pragma once

#include <vulkan/vulkan.h>

namespace ommx::layer {

inline constexpr VkStructureType kStructureTypeShaderCreateInfoEXT = VkStructureType(1000482002);
inline constexpr uint32_t kShaderCodeTypeSpirvEXT = 1;  // VK_SHADER_CODE_TYPE_SPIRV_EXT

using ShaderEXT = uint64_t;  // VkShaderEXT, a non-dispatchable handle

struct ShaderCreateInfoEXT {
  VkStructureType sType;
  const void* pNext;
  VkFlags flags;
  VkShaderStageFlagBits stage;
  VkShaderStageFlags nextStage;
  uint32_t codeType;
  size_t codeSize;
  const void* pCode;
  const char* pName;
  uint32_t setLayoutCount;
  const VkDescriptorSetLayout* pSetLayouts;
  uint32_t pushConstantRangeCount;
  const VkPushConstantRange* pPushConstantRanges;
  const VkSpecializationInfo* pSpecializationInfo;
};
static_assert(sizeof(ShaderCreateInfoEXT) == 96);

using PFN_CreateShadersEXT = VkResult(VKAPI_PTR*)(VkDevice, uint32_t, const ShaderCreateInfoEXT*,
                                                  const VkAllocationCallbacks*, ShaderEXT*);

}  // namespace ommx::layer
