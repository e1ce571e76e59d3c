// Running one compute shader once: the tests' and tools' way to execute
// (lowered) SPIR-V on the device.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "ommx/core/status.h"
#include "ommx/vkutil/context.h"

namespace ommx::vk {

struct DescriptorBinding {
  uint32_t set = 0;
  uint32_t binding = 0;
  VkDescriptorType type = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  VkBuffer buffer = VK_NULL_HANDLE;                                   // storage buffers
  VkAccelerationStructureKHR accelerationStructure = VK_NULL_HANDLE;  // TLAS
  VkImageView imageView = VK_NULL_HANDLE;  // combined image samplers (SHADER_READ_ONLY_OPTIMAL)
  VkSampler sampler = VK_NULL_HANDLE;
};

struct SpecializationValue {
  uint32_t constantId = 0;
  uint32_t value = 0;  // bool constants take 0 or 1
};

struct ComputeDispatch {
  std::span<const uint32_t> spirv;
  const char* entryPoint = "main";
  std::vector<DescriptorBinding> bindings;
  std::vector<SpecializationValue> specialization;
  std::vector<uint8_t> pushConstants;
  uint32_t groupCountX = 1, groupCountY = 1, groupCountZ = 1;
};

// A compute pipeline built once and dispatched many times (lavapipe compiles
// each pipeline with LLVM, which costs far more than a dispatch). The layout
// comes from the first dispatch description: its bindings, specialization
// and push-constant size.
class ComputePipeline {
 public:
  static Result<ComputePipeline> create(Context& context, const ComputeDispatch& layout);
  ComputePipeline();  // empty: create() makes a usable one
  ComputePipeline(ComputePipeline&&) noexcept;
  ComputePipeline& operator=(ComputePipeline&&) noexcept;
  ~ComputePipeline();

  // Binds `dispatch.bindings` (same set/binding/type as the layout), pushes
  // its constants, dispatches and waits.
  Status dispatch(const ComputeDispatch& dispatch);

 private:
  struct Objects;
  std::unique_ptr<Objects> o_;
};

// Creates the pipeline, dispatches once, waits, destroys everything.
Status runCompute(Context& context, const ComputeDispatch& dispatch);

}  // namespace ommx::vk
