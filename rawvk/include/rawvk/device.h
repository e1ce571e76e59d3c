// An instance and device as an application using VK_EXT_opacity_micromap
// creates them: ray queries, acceleration structures, buffer device
// addresses, synchronization2 and, when asked, the micromap extension with
// its feature. With the ommx layer the device is refused, naming why, when
// the layer is not loaded or does not expose the extension: a program
// that asked for the layer never runs without it.
#pragma once

#include <vulkan/vulkan.h>

#include <list>
#include <mutex>
#include <string>
#include <vector>

#include "rawvk/error.h"

namespace rawvk {

struct DeviceOptions {
  // Enable VK_LAYER_OMMX_opacity_micromap (found with findOmmxLayerDir) and
  // require VK_EXT_opacity_micromap from it.
  bool ommxLayer = true;
  // VK_LAYER_KHRONOS_validation below the ommx layer (it sees what the
  // driver sees), synchronization validation on; skipped when not installed.
  bool validation = false;
  // Only lavapipe (llvmpipe) is accepted: the samples and tests compare
  // images and traversal answers made on it.
  bool requireLavapipe = true;
  // VK_KHR_ray_tracing_pipeline and its feature (traceRayEXT programs).
  bool rayTracingPipeline = false;
};

// A host-visible, coherent buffer with a device address.
struct Buffer {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize size = 0;
  void* mapped = nullptr;
  VkDeviceAddress address = 0;
  template <class T>
  T* as() const {
    return static_cast<T*>(mapped);
  }
};

class Device {
 public:
  explicit Device(const DeviceOptions& options);  // throws Error
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  // A buffer owned by the device until release() or destruction; `data`
  // (size bytes) is copied in when given. `what` names it in errors.
  Buffer* buffer(VkDeviceSize size, VkBufferUsageFlags usage, const std::string& what,
                 const void* data = nullptr);
  void release(Buffer* buffer);

  VkCommandBuffer begin();                    // a primary command buffer, recording
  void submitAndWait(VkCommandBuffer cb);     // ends, submits, waits, frees it
  std::vector<std::string> messages() const;  // validation warnings and errors so far

  VkInstance instance = VK_NULL_HANDLE;
  VkPhysicalDevice physical = VK_NULL_HANDLE;
  VkDevice device = VK_NULL_HANDLE;
  VkQueue queue = VK_NULL_HANDLE;
  VkCommandPool pool = VK_NULL_HANDLE;
  std::string deviceName;
  std::string layerDir;  // where the ommx layer's manifest was found ("" without it)
  // Where the loader looked for the layer, first match wins: the user's
  // VK_LAYER_PATH / VK_ADD_LAYER_PATH folders, then layerDir, then its own.
  std::string layerSource;
  bool validation = false;
  VkPhysicalDeviceAccelerationStructurePropertiesKHR asProperties{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_PROPERTIES_KHR};
  VkPhysicalDeviceOpacityMicromapPropertiesEXT micromapProperties{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_PROPERTIES_EXT};

  // Extension entry points (the micromap ones only with the ommx layer).
  PFN_vkCreateMicromapEXT CreateMicromapEXT = nullptr;
  PFN_vkDestroyMicromapEXT DestroyMicromapEXT = nullptr;
  PFN_vkGetMicromapBuildSizesEXT GetMicromapBuildSizesEXT = nullptr;
  PFN_vkCmdBuildMicromapsEXT CmdBuildMicromapsEXT = nullptr;
  PFN_vkCreateAccelerationStructureKHR CreateAccelerationStructureKHR = nullptr;
  PFN_vkDestroyAccelerationStructureKHR DestroyAccelerationStructureKHR = nullptr;
  PFN_vkGetAccelerationStructureBuildSizesKHR GetAccelerationStructureBuildSizesKHR = nullptr;
  PFN_vkGetAccelerationStructureDeviceAddressKHR GetAccelerationStructureDeviceAddressKHR = nullptr;
  PFN_vkCmdBuildAccelerationStructuresKHR CmdBuildAccelerationStructuresKHR = nullptr;
  // With DeviceOptions::rayTracingPipeline.
  PFN_vkCreateRayTracingPipelinesKHR CreateRayTracingPipelinesKHR = nullptr;
  PFN_vkGetRayTracingShaderGroupHandlesKHR GetRayTracingShaderGroupHandlesKHR = nullptr;
  PFN_vkCmdTraceRaysKHR CmdTraceRaysKHR = nullptr;
  VkPhysicalDeviceRayTracingPipelinePropertiesKHR rayTracingProperties{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_PROPERTIES_KHR};

 private:
  void createInstance(const DeviceOptions& options);
  void pickPhysicalDevice(const DeviceOptions& options);
  void createDevice(const DeviceOptions& options);
  uint32_t hostVisibleType(uint32_t typeBits) const;
  void destroy();

  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDeviceMemoryProperties memory_{};
  std::list<Buffer> buffers_;
  mutable std::mutex messagesMutex_;
  std::vector<std::string> messages_;
  static VKAPI_ATTR VkBool32 VKAPI_CALL onMessage(VkDebugUtilsMessageSeverityFlagBitsEXT,
                                                  VkDebugUtilsMessageTypeFlagsEXT,
                                                  const VkDebugUtilsMessengerCallbackDataEXT*,
                                                  void*);
};

}  // namespace rawvk
