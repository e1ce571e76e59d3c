// A ray tracing pipeline built once and traced many times: the pipeline
// tests' and tools' way to run (lowered) ray-tracing stages on the device.
// Its shader binding table holds the ray generation group, then the miss
// groups, then the hit groups, each region in the order given.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "ommx/core/status.h"
#include "ommx/vkutil/compute.h"
#include "ommx/vkutil/context.h"

namespace ommx::vk {

struct RayTracingStage {
  VkShaderStageFlagBits stage = VK_SHADER_STAGE_RAYGEN_BIT_KHR;
  std::span<const uint32_t> spirv;
};

// A pipeline library (VK_KHR_pipeline_library) linked into the pipeline.
struct RayTracingLibraryDesc {
  std::vector<RayTracingStage> stages;
  std::vector<VkRayTracingShaderGroupCreateInfoKHR> groups;
  VkPipelineCreateFlags flags = 0;  // VK_PIPELINE_CREATE_LIBRARY_BIT_KHR is added
};

struct RayTracingPipelineDesc {
  std::vector<RayTracingStage> stages;
  std::vector<VkRayTracingShaderGroupCreateInfoKHR> groups;
  // Libraries: their groups follow the pipeline's own in the group order the
  // SBT indices below refer to.
  std::vector<RayTracingLibraryDesc> libraries;
  uint32_t maxPayloadSize = 32, maxHitAttributeSize = 8;  // the libraries' interface
  uint32_t raygenGroup = 0;
  std::vector<uint32_t> missGroups;  // miss index i is missGroups[i]
  std::vector<uint32_t> hitGroups;   // SBT hit record i is hitGroups[i]
  // The layout: set, binding and type of each descriptor (all stages see all).
  std::vector<DescriptorBinding> bindings;
  uint32_t pushConstantSize = 0;
  uint32_t maxRecursionDepth = 1;
  VkPipelineCreateFlags flags = 0;
  // Specialization constants, given to every stage of the pipeline (not to
  // its libraries'): a stage without the constant ignores it.
  std::vector<SpecializationValue> specialization;
};

class RayTracingPipeline {
 public:
  static Result<RayTracingPipeline> create(Context& context, const RayTracingPipelineDesc& desc);
  RayTracingPipeline();
  RayTracingPipeline(RayTracingPipeline&&) noexcept;
  RayTracingPipeline& operator=(RayTracingPipeline&&) noexcept;
  ~RayTracingPipeline();

  // Binds `bindings` (as in the layout), pushes `pushConstants`, traces
  // width x height rays and waits.
  Status trace(std::span<const DescriptorBinding> bindings, std::span<const uint8_t> pushConstants,
               uint32_t width, uint32_t height = 1);

  // vkGetRayTracingShaderGroupStackSizeKHR of one shader of a group.
  VkDeviceSize groupStackSize(uint32_t group, VkShaderGroupShaderKHR shader) const;

 private:
  struct Objects;
  std::unique_ptr<Objects> o_;
};

}  // namespace ommx::vk
