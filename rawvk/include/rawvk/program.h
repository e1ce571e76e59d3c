// What every rawvk program (compute or ray tracing) holds: descriptor set 0,
// a pipeline layout over it with one push-constant range for its stages, and
// the pipeline the program creates; released in reverse, also when the
// program's constructor throws.
#pragma once

#include <vulkan/vulkan.h>

#include <vector>

#include "rawvk/descriptor_set.h"
#include "rawvk/device.h"

namespace rawvk {

class Program {
 public:
  Program(const Program&) = delete;
  Program& operator=(const Program&) = delete;

 protected:
  // Creates set 0 of `bindings` and the layout (throws Error).
  Program(Device& device, const std::vector<Binding>& bindings, VkShaderStageFlags stages,
          uint32_t pushBytes, VkPipelineBindPoint bindPoint);
  ~Program();
  // Binds the pipeline and set 0, pushes `push` (pushBytes) to the stages.
  void bind(VkCommandBuffer cb, const void* push) const;

  Device& device_;
  const VkShaderStageFlags stages_;
  const uint32_t pushBytes_;
  const VkPipelineBindPoint bindPoint_;
  DescriptorSet set_;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
};

}  // namespace rawvk
