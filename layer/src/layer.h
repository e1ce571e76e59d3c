// VK_LAYER_OMMX_opacity_micromap: state shared by the layer's entry points.
// Per-instance and per-device state is keyed by the dispatch key (the
// loader's table pointer at the start of every dispatchable handle), as in
// the Vulkan-ExtensionLayer layers. No handle is wrapped except the layer's
// own VkMicromapEXT and the micromap query pools, which never reach the
// driver.
#pragma once

#include <vulkan/vk_layer.h>
#include <vulkan/vulkan.h>

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

namespace ommx::layer {

inline constexpr const char* kLayerName = "VK_LAYER_OMMX_opacity_micromap";

inline void* dispatchKey(const void* handle) { return *static_cast<void* const*>(handle); }

// Messages the layer has no Vulkan way to return (refused device creation,
// undefined inputs it recorded around).
void report(const std::string& message);

struct InstanceData {
  VkInstance instance = VK_NULL_HANDLE;
  uint32_t apiVersion = VK_API_VERSION_1_0;
  PFN_vkGetInstanceProcAddr nextGipa = nullptr;
  PFN_vkDestroyInstance DestroyInstance = nullptr;
  PFN_vkEnumerateDeviceExtensionProperties EnumerateDeviceExtensionProperties = nullptr;
  PFN_vkGetPhysicalDeviceFeatures2 GetPhysicalDeviceFeatures2 = nullptr;
  PFN_vkGetPhysicalDeviceProperties2 GetPhysicalDeviceProperties2 = nullptr;
  PFN_vkGetPhysicalDeviceMemoryProperties GetPhysicalDeviceMemoryProperties = nullptr;
};

// The device-level functions the layer calls down to.
// One function a line (clang-format cannot settle on a macro list).
// clang-format off
#define OMMX_LAYER_DEVICE_FUNCTIONS(X) \
  X(DestroyDevice) \
  X(CreateBuffer) \
  X(DestroyBuffer) \
  X(GetBufferDeviceAddress) \
  X(GetBufferMemoryRequirements) \
  X(GetDeviceBufferMemoryRequirements) \
  X(AllocateMemory) \
  X(FreeMemory) \
  X(BindBufferMemory) \
  X(MapMemory) \
  X(UnmapMemory) \
  X(CreateShaderModule) \
  X(DestroyShaderModule) \
  X(CreatePipelineLayout) \
  X(DestroyPipelineLayout) \
  X(CreateComputePipelines) \
  X(DestroyPipeline) \
  X(CmdBindPipeline) \
  X(CmdPushConstants) \
  X(CmdDispatch) \
  X(CmdPipelineBarrier) \
  X(CmdPipelineBarrier2) \
  X(CmdSetEvent2) \
  X(CmdWaitEvents2) \
  X(CmdWriteTimestamp2) \
  X(QueueSubmit2) \
  X(CmdUpdateBuffer) \
  X(CmdFillBuffer) \
  X(CreateQueryPool) \
  X(DestroyQueryPool) \
  X(GetQueryPoolResults) \
  X(CmdResetQueryPool) \
  X(ResetQueryPool) \
  X(CmdCopyQueryPoolResults) \
  X(BeginCommandBuffer) \
  X(AllocateCommandBuffers) \
  X(FreeCommandBuffers) \
  X(DestroyCommandPool) \
  X(ResetCommandPool) \
  X(SetDebugUtilsObjectNameEXT) \
  X(SetDebugUtilsObjectTagEXT) \
  X(SetPrivateData) \
  X(GetPrivateData)
// clang-format on

struct DeviceDispatch {
#define OMMX_DECLARE(name) PFN_vk##name name = nullptr;
  OMMX_LAYER_DEVICE_FUNCTIONS(OMMX_DECLARE)
#undef OMMX_DECLARE
};

// A VkMicromapEXT: a range of the application's buffer holding the device
// image (glsl/ommx/micromap_layout.h).
struct Micromap {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceSize offset = 0;
  VkDeviceSize size = 0;
  VkMicromapTypeEXT type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
  VkDeviceAddress address = 0;
};

// A query pool of type MICROMAP_SERIALIZATION_SIZE / MICROMAP_COMPACTED_SIZE,
// which the driver cannot create: 16 bytes per query {u64 value, u32
// available, u32 0} in host-visible, coherent layer memory.
struct QueryPool {
  VkQueryType type;
  uint32_t count = 0;
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  uint8_t* mapped = nullptr;
  VkDeviceAddress address = 0;
};
inline constexpr VkDeviceSize kQuerySlotBytes = 16;

// What a layer dispatch disturbs in a command buffer and must put back.
struct CommandBufferState {
  VkCommandPool pool = VK_NULL_HANDLE;
  VkPipeline computePipeline = VK_NULL_HANDLE;
  struct Push {
    VkPipelineLayout layout;
    VkShaderStageFlags stages;
    uint32_t offset, size;
  };
  std::vector<Push> pushes;  // distinct (layout, stages, range) in order
  std::vector<uint8_t> pushBytes;
};

enum class LayerPipeline {
  kBuildSizes,
  kBuildScan,
  kBuildRecords,
  kBuildData,
  kClone,
  kSerialize,
  kDeserializeHeader,
  kDeserializeBody,
  kQueryWrite,
  kQueryCopy,
  kCount
};

struct DeviceData {
  VkDevice device = VK_NULL_HANDLE;
  VkPhysicalDevice physicalDevice = VK_NULL_HANDLE;
  InstanceData* instance = nullptr;
  PFN_vkGetDeviceProcAddr nextGdpa = nullptr;
  DeviceDispatch vk;
  // Emulating VK_EXT_opacity_micromap; false = pure pass-through.
  bool active = false;
  uint32_t maxLevel = 12;  // for 2- and 4-state
  VkPhysicalDeviceMemoryProperties memory{};

  std::mutex mutex;                                        // everything below
  std::unordered_map<VkBuffer, VkDeviceSize> bufferSizes;  // buffers with device addresses
  std::multimap<VkDeviceAddress, std::pair<VkDeviceAddress, VkBuffer>> addressRanges;
  std::unordered_map<VkBuffer, VkDeviceAddress> bufferAddresses;
  std::unordered_map<uint64_t, std::unique_ptr<Micromap>> micromaps;
  std::unordered_map<uint64_t, std::unique_ptr<QueryPool>> queryPools;
  std::unordered_map<VkCommandBuffer, CommandBufferState> commandBuffers;
  std::map<std::pair<uint64_t, uint64_t>, uint64_t> privateData;  // (slot, handle) -> value
  std::unordered_map<uint64_t, std::string> objectNames;          // layer handles only

  VkPipelineLayout pipelineLayout = VK_NULL_HANDLE;
  std::array<VkPipeline, size_t(LayerPipeline::kCount)> pipelines{};

  // Bytes readable at `address` inside one buffer the application gave a
  // device address to, 0 if it lies in none. Caller holds `mutex`.
  VkDeviceSize availableAt(VkDeviceAddress address) const;
  // Caller holds `mutex`. Null when the handle is not one of the layer's.
  Micromap* micromap(VkMicromapEXT handle);
  QueryPool* queryPool(VkQueryPool handle);
  // Created on first use. Caller holds `mutex`.
  VkPipeline pipeline(LayerPipeline which);
};

DeviceData* deviceData(const void* dispatchable);

// The layer's device hooks by name (layer.cpp and micromaps.cpp), for
// vkGetDeviceProcAddr on an active device.
PFN_vkVoidFunction micromapHook(const char* name);

// Command recording helpers (micromaps.cpp).
void restoreState(DeviceData& d, VkCommandBuffer cb);  // caller holds mutex
void destroyLayerObjects(DeviceData& d);

}  // namespace ommx::layer
