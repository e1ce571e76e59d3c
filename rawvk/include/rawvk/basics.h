// The Vulkan queries and create-info chores every program that makes its own
// instance and device repeats: whether a layer or device extension is
// there, a memory type, the compute queue, the validation layer's messenger
// chain, a one-queue device, a pipeline layout, a blocking submit, a
// sampled image's create info and its layout barriers. Vulkan alone (no ommx
// code), returning VkResult or a sentinel, so that rawvk, ommx's helpers and
// the layer tests' harness share them.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <span>
#include <vector>

namespace rawvk {

inline constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";

bool hasInstanceLayer(const char* name);
bool hasDeviceExtension(VkPhysicalDevice physical, const char* name);

// The first memory type among `typeBits` with all of `want`; UINT32_MAX when none.
uint32_t findMemoryType(const VkPhysicalDeviceMemoryProperties& memory, uint32_t typeBits,
                        VkMemoryPropertyFlags want);

// The first queue family with compute; UINT32_MAX when none.
uint32_t computeQueueFamily(VkPhysicalDevice physical);

// What VkInstanceCreateInfo::pNext carries for VK_LAYER_KHRONOS_validation
// with synchronization validation on: a messenger for warnings and errors
// (general, validation, performance) calling `callback` with `user`, then the
// validation features. `messenger` heads the chain; pinned (it points into
// itself). Enable VK_EXT_debug_utils and VK_EXT_validation_features with it.
struct ValidationChain {
  ValidationChain(PFN_vkDebugUtilsMessengerCallbackEXT callback, void* user);
  ValidationChain(const ValidationChain&) = delete;
  ValidationChain& operator=(const ValidationChain&) = delete;

  VkValidationFeatureEnableEXT enable = VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT;
  VkValidationFeaturesEXT features{VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT};
  VkDebugUtilsMessengerCreateInfoEXT messenger{
      VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
};

// The instance's own messenger for `info` (its pNext dropped): the one
// chained to VkInstanceCreateInfo only covers vkCreateInstance and
// vkDestroyInstance.
VkResult createMessenger(VkInstance instance, const VkDebugUtilsMessengerCreateInfoEXT& info,
                         VkDebugUtilsMessengerEXT* messenger);
void destroyMessenger(VkInstance instance, VkDebugUtilsMessengerEXT messenger);

// A device with one queue of `family` (priority 1), `features` as
// VkDeviceCreateInfo::pNext and `extensions` enabled.
VkResult createDevice(VkPhysicalDevice physical, uint32_t family, const void* features,
                      const std::vector<const char*>& extensions, VkDevice* device);

// A pipeline layout of `sets` and, when pushBytes is not 0, one push-constant
// range of pushBytes for `stages`.
VkResult createPipelineLayout(VkDevice device, std::span<const VkDescriptorSetLayout> sets,
                              VkShaderStageFlags stages, uint32_t pushBytes,
                              VkPipelineLayout* layout);

// Submits `cb` (ended) to `queue`, waits for the queue to idle, then frees
// `cb` back to `pool` whatever the outcome; the first failure is returned.
VkResult submitWaitAndFree(VkDevice device, VkQueue queue, VkCommandPool pool, VkCommandBuffer cb);

// A 2D, single-mip, single-layer, optimal-tiling image of `format` for
// sampling, filled by copies (SAMPLED | TRANSFER_DST), layout UNDEFINED.
VkImageCreateInfo sampledImageInfo(VkFormat format, uint32_t width, uint32_t height);

// A synchronization2 barrier on the one colour mip and layer of `image`,
// moving it from `oldLayout` to `newLayout`.
void imageBarrier(VkCommandBuffer cb, VkImage image, VkPipelineStageFlags2 srcStage,
                  VkAccessFlags2 srcAccess, VkPipelineStageFlags2 dstStage,
                  VkAccessFlags2 dstAccess, VkImageLayout oldLayout, VkImageLayout newLayout);

}  // namespace rawvk
