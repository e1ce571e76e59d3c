// Running one compute shader once: the tests' and tools' way to execute
// (lowered) SPIR-V on the device.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <span>
#include <vector>

#include "ommx/status.h"
#include "ommx/vk/context.h"

namespace ommx::vk {

struct DescriptorBinding {
  uint32_t set = 0;
  uint32_t binding = 0;
  VkDescriptorType type = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  VkBuffer buffer = VK_NULL_HANDLE;                            // storage buffers
  VkAccelerationStructureKHR accelerationStructure = VK_NULL_HANDLE;  // TLAS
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

// Creates the pipeline, dispatches once, waits, destroys everything.
Status runCompute(Context& context, const ComputeDispatch& dispatch);

}  // namespace ommx::vk
