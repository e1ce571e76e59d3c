// One ray tracing pipeline over descriptor set 0, created from SPIR-V
// exactly as given (with the ommx layer it is the layer that lowers the
// stages), with its shader binding table: one raygen group, miss groups and
// hit groups, each record a group handle.
#pragma once

#include <vulkan/vulkan.h>

#include <span>
#include <vector>

#include "rawvk/descriptor_set.h"
#include "rawvk/device.h"
#include "rawvk/program.h"

namespace rawvk {

struct TracingStage {
  VkShaderStageFlagBits stage;
  std::span<const uint32_t> spirv;
};

struct TracingDesc {
  std::vector<TracingStage> stages;
  std::vector<VkRayTracingShaderGroupCreateInfoKHR> groups;
  uint32_t raygenGroup = 0;
  std::vector<uint32_t> missGroups, hitGroups;
  std::vector<Binding> bindings;
  uint32_t pushConstantBytes = 0;
  VkPipelineCreateFlags flags = 0;
};

class TracingProgram : Program {
 public:
  TracingProgram(Device& device, const TracingDesc& desc);  // throws Error
  ~TracingProgram();

  // Binds the pipeline and set 0, pushes `push`, traces width × 1 × 1.
  void record(VkCommandBuffer cb, const void* push, uint32_t width);

 private:
  Buffer* sbt_ = nullptr;
  VkStridedDeviceAddressRegionKHR raygen_{}, miss_{}, hit_{}, callable_{};
};

}  // namespace rawvk
