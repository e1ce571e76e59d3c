// VK_LAYER_OMMX_opacity_micromap: state shared by the layer's entry points
// (which entry points there are, and the file of each hook:
// entry_points.h).
// Per-instance and per-device state is keyed by the dispatch key (the
// loader's table pointer at the start of every dispatchable handle), as in
// the Vulkan-ExtensionLayer layers. No handle is wrapped except the layer's
// own VkMicromapEXT and the micromap query pools, which never reach the
// driver.
#pragma once

#include <vulkan/vk_layer.h>
#include <vulkan/vulkan.h>

#include "entry_points.h"
#include "ommx/passes/validation.h"
#include "settings.h"

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

namespace ommx::layer {

inline constexpr const char* kLayerName = "VK_LAYER_OMMX_opacity_micromap";

inline void* dispatchKey(const void* handle) { return *static_cast<void* const*>(handle); }

// pNext chains.
template <class T>
const T* findInChain(const void* pNext, VkStructureType sType) {
  for (auto* s = static_cast<const VkBaseInStructure*>(pNext); s; s = s->pNext)
    if (s->sType == sType) return reinterpret_cast<const T*>(s);
  return nullptr;
}

// Removes the first structure of `sType` from a chain the caller owns for
// the duration of a call; restore() puts it back.
struct ChainUnlink {
  VkBaseOutStructure* prev = nullptr;
  VkBaseOutStructure* removed = nullptr;
  void** headSlot = nullptr;
  ChainUnlink(void** head, VkStructureType sType) {
    headSlot = head;
    VkBaseOutStructure* p = nullptr;
    for (auto* s = static_cast<VkBaseOutStructure*>(*head); s; p = s, s = s->pNext) {
      if (s->sType != sType) continue;
      removed = s;
      prev = p;
      if (p)
        p->pNext = s->pNext;
      else
        *head = s->pNext;
      return;
    }
  }
  void restore() {
    if (!removed) return;
    if (prev)
      prev->pNext = removed;
    else
      *headSlot = removed;
    removed = nullptr;
  }
  ChainUnlink(const ChainUnlink&) = delete;
  ChainUnlink& operator=(const ChainUnlink&) = delete;
  ~ChainUnlink() { restore(); }
};

// Messages the layer has no Vulkan way to return (refused device creation,
// undefined inputs it recorded around).
void report(const std::string& message);

// The next layer's instance functions are its base (entry_points.h).
struct InstanceData : InstanceDispatch {
  VkInstance instance = VK_NULL_HANDLE;
  uint32_t apiVersion = VK_API_VERSION_1_0;
  PFN_vkGetInstanceProcAddr nextGipa = nullptr;
  Settings settings;                    // read at vkCreateInstance (settings.h)
  std::atomic<uint32_t> messengers{0};  // the application's live debug-utils messengers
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

// A buffer of the layer's own with a device address; `mapped` when
// host-visible.
struct LayerBuffer {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize size = 0;
  VkDeviceAddress address = 0;
  uint8_t* mapped = nullptr;
};

// A query pool of type MICROMAP_SERIALIZATION_SIZE / MICROMAP_COMPACTED_SIZE,
// which the driver cannot create: 16 bytes per query {u64 value, u32
// available, u32 0} in host-visible, coherent layer memory.
struct QueryPool {
  VkQueryType type;
  uint32_t count = 0;
  LayerBuffer storage;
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

struct DeviceData;

// The registry (glsl/ommx/registry_layout.h) and its host-side allocation
// state: free TLAS slots and the BLAS hash's occupancy (registry.cpp).
struct Registry {
  LayerBuffer buffer;  // host-visible, coherent
  uint32_t slotCapacity = 0, blasCapacity = 0, maxProbe = 0, blasLive = 0;
  std::vector<uint32_t> freeSlots;  // slot 0 is never handed out
  uint32_t nextSlot = 1;
  VkDeviceAddress slotAddress(uint32_t slot) const;
  VkDeviceAddress blasEntryAddress(uint32_t entry) const;
};

// What a TLAS build leaves for lowered shaders: its slot and the buffer the
// prep dispatch writes (driver instances, then the instance records).
// Shared by a TLAS and its copies, whose driver instances name the same
// slot; freed with the last of them.
struct TlasRecords {
  DeviceData* device = nullptr;
  uint32_t slot = 0;
  uint32_t capacity = 0;  // instances the buffer holds
  LayerBuffer buffer;
  // Buffers of earlier builds: work recorded before a rebuild may still
  // read them, so they live as long as the TLAS.
  std::vector<LayerBuffer> retired;
  ~TlasRecords();
};

// What a BLAS build leaves: its geometry records and index copies. Shared
// by a BLAS and its copies (a copy's registry entry points at the same
// records).
struct BlasRecords {
  DeviceData* device = nullptr;
  LayerBuffer buffer;
  std::vector<LayerBuffer> retired;  // as TlasRecords::retired
  ~BlasRecords();
};

inline constexpr uint32_t kNoEntry = UINT32_MAX;

struct AccelerationStructure {
  VkAccelerationStructureTypeKHR type = VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR;
  VkDeviceAddress address = 0;
  uint32_t entry = kNoEntry;  // its registry BLAS entry (bottom-level and generic)
  std::shared_ptr<BlasRecords> blas;
  std::shared_ptr<TlasRecords> tlas;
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
  kIndexCopy,
  kInstancePrep,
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
  // Whether the driver keeps ray-flag bits it does not know from
  // OpTraceRayKHR to the stages' IncomingRayFlagsKHR, which carry the
  // traced rays' emulated flags (docs/ray-tracing.md): known for lavapipe.
  bool keepsUnknownRayFlagBits = true;
  std::atomic<bool> warnedRayFlagBits{false};                        // said once per device
  std::atomic<bool> warnedDeserializedAccelerationStructure{false};  // likewise
  // The rules the driver takes SPIR-V by on this device, which lowered
  // modules are validated with (shader_modules.cpp).
  ValidationOptions validation;

  // Command buffers' state (command_buffers.cpp), under a lock of its own:
  // the map changes only when command buffers are allocated or freed, and
  // each state is the application's to synchronize as its command buffer is
  // (recording into one from two threads at once is invalid usage), so
  // threads recording different command buffers only share the lock.
  std::shared_mutex commandBufferMutex;
  std::unordered_map<VkCommandBuffer, std::unique_ptr<CommandBufferState>> commandBuffers;
  // The state of `cb`, made on first sight of a command buffer the layer did
  // not see allocated.
  CommandBufferState& commandBufferState(VkCommandBuffer cb);

  std::mutex mutex;                                        // everything below
  std::unordered_map<VkBuffer, VkDeviceSize> bufferSizes;  // buffers with device addresses
  std::multimap<VkDeviceAddress, std::pair<VkDeviceAddress, VkBuffer>> addressRanges;
  std::unordered_map<VkBuffer, VkDeviceAddress> bufferAddresses;
  std::unordered_map<uint64_t, std::unique_ptr<Micromap>> micromaps;
  std::unordered_map<uint64_t, std::unique_ptr<QueryPool>> queryPools;
  // Private data of the layer's own handles (handles.cpp): (slot, handle)
  // -> value, erased with the handle.
  std::map<std::pair<uint64_t, uint64_t>, uint64_t> privateData;
  std::unordered_map<VkAccelerationStructureKHR, AccelerationStructure> accelerationStructures;
  Registry registry;
  // Shader modules the pass could not lower: pipelines using them fail.
  std::unordered_map<VkShaderModule, std::string> unlowerable;
  // Ray-tracing modules, kept as the application gave them: a pipeline's
  // stages are lowered together when the pipeline is created.
  std::unordered_map<VkShaderModule, std::vector<uint32_t>> rayTracingModules;
  // Ray tracing pipeline libraries the layer lowered: whether micromaps
  // apply in them (a pipeline linking them must agree).
  std::unordered_map<VkPipeline, bool> rayTracingLibraries;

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

// The state of a dispatchable handle's instance or device (loader.cpp);
// null for one the layer did not create.
InstanceData* instanceData(const void* dispatchable);
DeviceData* deviceData(const void* dispatchable);
// A created device's state enters the map; taken out when it is destroyed.
void addDevice(std::unique_ptr<DeviceData> data);
std::unique_ptr<DeviceData> takeDevice(VkDevice device);

// What the layer keeps of one of its own handles besides the object
// (private data), dropped when the handle is destroyed, before the handle
// value can come back for a new object (handles.cpp). Caller holds `mutex`.
void forgetLayerHandle(DeviceData& d, uint64_t handle);

// An error the application should see: through its debug-utils messengers
// when it has one (as a validation error from this layer), else on stderr.
void reportFor(DeviceData& d, const std::string& message,
               VkDebugUtilsMessageSeverityFlagBitsEXT severity =
                   VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT);
// The same before a device exists (vkCreateDevice refusing).
void reportFor(InstanceData* inst, const std::string& message,
               VkDebugUtilsMessageSeverityFlagBitsEXT severity =
                   VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT);

// The spirv-val rules of a device created with `info` at `apiVersion` (the
// lower of the instance's and the physical device's): its target
// environment and the layouts and modes the enabled features allow.
// shader_modules.cpp.
ValidationOptions validationRules(const VkDeviceCreateInfo& info, uint32_t apiVersion);

// Whether a module declares RayTracingKHR (a ray-tracing stage, lowered with
// its pipeline rather than on its own). shader_modules.cpp.
bool declaresRayTracing(std::span<const uint32_t> words);

// memory.cpp. Buffers usable as storage, transfer destination and
// acceleration-structure build input, at a device address.
VkResult createLayerBuffer(DeviceData& d, VkDeviceSize size, bool hostVisible, LayerBuffer& out);
void destroyLayerBuffer(DeviceData& d, LayerBuffer& b);

// registry.cpp. Caller holds `mutex`.
VkResult createRegistry(DeviceData& d);
void destroyRegistry(DeviceData& d);
// A registry BLAS entry for `address` (kNoEntry when the table is full).
uint32_t insertBlasEntry(DeviceData& d, VkDeviceAddress address);
void eraseBlasEntry(DeviceData& d, uint32_t entry);
uint32_t allocateSlot(DeviceData& d);  // 0 when every slot is taken
void freeSlot(DeviceData& d, uint32_t slot);

}  // namespace ommx::layer
