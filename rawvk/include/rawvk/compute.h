// One compute pipeline over descriptor set 0, created from SPIR-V exactly as
// given (with the ommx layer it is the layer that lowers the module's ray
// queries). The times of vkCreateShaderModule and vkCreateComputePipelines
// are kept: where the layer's lowering cost shows.
#pragma once

#include <vulkan/vulkan.h>

#include <span>
#include <utility>
#include <vector>

#include "rawvk/descriptor_set.h"
#include "rawvk/device.h"
#include "rawvk/program.h"

namespace rawvk {

class ComputeProgram : Program {
 public:
  // `specialization`: (constant id, 32-bit value) pairs.
  ComputeProgram(Device& device, std::span<const uint32_t> spirv,
                 const std::vector<Binding>& bindings, uint32_t pushConstantBytes,
                 const std::vector<std::pair<uint32_t, uint32_t>>& specialization = {});

  // Binds the pipeline and set 0, pushes `push` (pushConstantBytes), dispatches.
  void record(VkCommandBuffer cb, const void* push, uint32_t groupsX, uint32_t groupsY = 1,
              uint32_t groupsZ = 1);

  double moduleSeconds = 0, pipelineSeconds = 0;
};

}  // namespace rawvk
