// A minimal Vulkan device for ommx's tests, samples and tools: one compute
// queue, ray queries, acceleration structures and buffer device addresses,
// with the Khronos validation layer when it is installed. Applications bring
// their own device; nothing in the emulation requires this class.
#pragma once

#include <vulkan/vulkan.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "ommx/core/status.h"

namespace ommx::vk {

std::string resultName(VkResult result);
// "vkCreateImage failed: VK_ERROR_OUT_OF_DEVICE_MEMORY"
Status vkError(const char* call, VkResult result);

struct ContextOptions {
  // Route the loader to lavapipe only (VK_DRIVER_FILES) unless the caller's
  // environment already picks a driver, and refuse any other device.
  bool requireLavapipe = true;
  // Enable VK_LAYER_KHRONOS_validation; every message it sends is recorded.
  bool validation = true;
};

class Context;

// A host-visible, coherent buffer with a device address; move-only.
class Buffer {
 public:
  Buffer() = default;
  Buffer(Buffer&& other) noexcept { *this = std::move(other); }
  Buffer& operator=(Buffer&& other) noexcept;
  ~Buffer() { reset(); }
  void reset();

  VkBuffer handle() const { return buffer_; }
  VkDeviceSize size() const { return size_; }
  VkDeviceAddress address() const { return address_; }
  void* data() const { return mapped_; }
  template <class T>
  T* as() const {
    return static_cast<T*>(mapped_);
  }

 private:
  friend class Context;
  std::shared_ptr<std::atomic<uint32_t>> allocations_;  // the context's live count
  VkDevice device_ = VK_NULL_HANDLE;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  VkDeviceSize size_ = 0;
  VkDeviceAddress address_ = 0;
  void* mapped_ = nullptr;
};

class Context {
 public:
  static Result<std::unique_ptr<Context>> create(const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  VkInstance instance() const { return instance_; }
  VkPhysicalDevice physicalDevice() const { return physicalDevice_; }
  VkDevice device() const { return device_; }
  VkQueue queue() const { return queue_; }
  const std::string& deviceName() const { return deviceName_; }
  const std::string& driverInfo() const { return driverInfo_; }
  bool validationEnabled() const { return validation_; }

  // Validation messages (warnings and errors) received so far.
  std::vector<std::string> validationMessages() const;

  // `size` is rounded up to at least 16 bytes; the memory starts zeroed.
  Result<Buffer> createBuffer(VkDeviceSize size, VkBufferUsageFlags usage);
  Result<Buffer> createBuffer(const void* data, VkDeviceSize size, VkBufferUsageFlags usage);

  // Records commands into a fresh command buffer, submits and waits.
  Status submitAndWait(const std::function<void(VkCommandBuffer)>& record);

  // Extension entry points.
  PFN_vkCreateAccelerationStructureKHR vkCreateAccelerationStructureKHR = nullptr;
  PFN_vkDestroyAccelerationStructureKHR vkDestroyAccelerationStructureKHR = nullptr;
  PFN_vkGetAccelerationStructureBuildSizesKHR vkGetAccelerationStructureBuildSizesKHR = nullptr;
  PFN_vkCmdBuildAccelerationStructuresKHR vkCmdBuildAccelerationStructuresKHR = nullptr;
  PFN_vkGetAccelerationStructureDeviceAddressKHR vkGetAccelerationStructureDeviceAddressKHR =
      nullptr;

  PFN_vkCreateRayTracingPipelinesKHR vkCreateRayTracingPipelinesKHR = nullptr;
  PFN_vkGetRayTracingShaderGroupHandlesKHR vkGetRayTracingShaderGroupHandlesKHR = nullptr;
  PFN_vkGetRayTracingShaderGroupStackSizeKHR vkGetRayTracingShaderGroupStackSizeKHR = nullptr;
  PFN_vkCmdTraceRaysKHR vkCmdTraceRaysKHR = nullptr;

  uint32_t scratchAlignment() const { return scratchAlignment_; }
  // Whether VK_KHR_ray_tracing_pipeline is enabled (when the device has it).
  bool hasRayTracingPipeline() const { return rayTracingPipeline_; }
  const VkPhysicalDeviceRayTracingPipelinePropertiesKHR& rayTracingProperties() const {
    return rayTracingProperties_;
  }

 private:
  Context() = default;
  static VKAPI_ATTR VkBool32 VKAPI_CALL onDebugMessage(
      VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT type,
      const VkDebugUtilsMessengerCallbackDataEXT* data, void* user);

  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDevice physicalDevice_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queueFamily_ = 0;
  VkCommandPool commandPool_ = VK_NULL_HANDLE;
  std::string deviceName_;
  std::string driverInfo_;
  bool validation_ = false;
  uint32_t scratchAlignment_ = 256;
  bool rayTracingPipeline_ = false;
  VkPhysicalDeviceRayTracingPipelinePropertiesKHR rayTracingProperties_{};
  VkPhysicalDeviceMemoryProperties memoryProperties_{};
  std::shared_ptr<std::atomic<uint32_t>> allocations_ =
      std::make_shared<std::atomic<uint32_t>>(0);  // live buffer allocations
  uint32_t maxAllocations_ = 4096;                 // maxMemoryAllocationCount
  mutable std::mutex messagesMutex_;
  std::vector<std::string> messages_;
  std::mutex submitMutex_;
};

}  // namespace ommx::vk
