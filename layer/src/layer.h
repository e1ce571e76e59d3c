// VK_LAYER_OMMX_opacity_micromap: state shared by the layer's entry points.
// Per-instance and per-device state is keyed by the dispatch key (the
// loader's table pointer at the start of every dispatchable handle), as in
// the Vulkan-ExtensionLayer layers. No handle is wrapped except the layer's
// own VkMicromapEXT and the micromap query pools, which never reach the
// driver.
#pragma once

#include <vulkan/vk_layer.h>
#include <vulkan/vulkan.h>

#include "ommx/passes/validation.h"
#include "shader_object.h"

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

struct InstanceData {
  VkInstance instance = VK_NULL_HANDLE;
  uint32_t apiVersion = VK_API_VERSION_1_0;
  PFN_vkGetInstanceProcAddr nextGipa = nullptr;
  PFN_vkDestroyInstance DestroyInstance = nullptr;
  PFN_vkEnumerateDeviceExtensionProperties EnumerateDeviceExtensionProperties = nullptr;
  PFN_vkGetPhysicalDeviceFeatures2 GetPhysicalDeviceFeatures2 = nullptr;
  PFN_vkGetPhysicalDeviceProperties2 GetPhysicalDeviceProperties2 = nullptr;
  PFN_vkGetPhysicalDeviceMemoryProperties GetPhysicalDeviceMemoryProperties = nullptr;
  PFN_vkGetPhysicalDeviceProperties GetPhysicalDeviceProperties = nullptr;
  PFN_vkCreateDebugUtilsMessengerEXT CreateDebugUtilsMessengerEXT = nullptr;
  PFN_vkDestroyDebugUtilsMessengerEXT DestroyDebugUtilsMessengerEXT = nullptr;
  PFN_vkSubmitDebugUtilsMessageEXT SubmitDebugUtilsMessageEXT = nullptr;
  std::atomic<uint32_t> messengers{0};  // the application's live debug-utils messengers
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
  X(GetPrivateData) \
  X(CmdCopyBuffer) \
  X(CreateAccelerationStructureKHR) \
  X(DestroyAccelerationStructureKHR) \
  X(GetAccelerationStructureDeviceAddressKHR) \
  X(GetAccelerationStructureBuildSizesKHR) \
  X(CmdBuildAccelerationStructuresKHR) \
  X(CmdCopyAccelerationStructureKHR) \
  X(CmdCopyAccelerationStructureToMemoryKHR) \
  X(CmdCopyMemoryToAccelerationStructureKHR) \
  X(CreateGraphicsPipelines) \
  X(CreateRayTracingPipelinesKHR) \
  X(CreateRenderPass2)
// clang-format on

struct DeviceDispatch {
#define OMMX_DECLARE(name) PFN_vk##name name = nullptr;
  OMMX_LAYER_DEVICE_FUNCTIONS(OMMX_DECLARE)
#undef OMMX_DECLARE
  PFN_CreateShadersEXT CreateShadersEXT = nullptr;  // shader_object.h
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

  std::mutex mutex;                                        // everything below
  std::unordered_map<VkBuffer, VkDeviceSize> bufferSizes;  // buffers with device addresses
  std::multimap<VkDeviceAddress, std::pair<VkDeviceAddress, VkBuffer>> addressRanges;
  std::unordered_map<VkBuffer, VkDeviceAddress> bufferAddresses;
  std::unordered_map<uint64_t, std::unique_ptr<Micromap>> micromaps;
  std::unordered_map<uint64_t, std::unique_ptr<QueryPool>> queryPools;
  std::unordered_map<VkCommandBuffer, CommandBufferState> commandBuffers;
  std::map<std::pair<uint64_t, uint64_t>, uint64_t> privateData;  // (slot, handle) -> value
  std::unordered_map<uint64_t, std::string> objectNames;          // layer handles only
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

DeviceData* deviceData(const void* dispatchable);

// An error the application should see: through its debug-utils messengers
// when it has one (as a validation error from this layer), else on stderr.
void reportFor(DeviceData& d, const std::string& message,
               VkDebugUtilsMessageSeverityFlagBitsEXT severity =
                   VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT);
// The same before a device exists (vkCreateDevice refusing).
void reportFor(InstanceData* inst, const std::string& message,
               VkDebugUtilsMessageSeverityFlagBitsEXT severity =
                   VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT);

// The layer's device hooks by name (layer.cpp and micromaps.cpp), for
// vkGetDeviceProcAddr on an active device.
PFN_vkVoidFunction micromapHook(const char* name);

// A hooked entry point by name. Each file keeps its own table.
struct Hook {
  const char* name;
  PFN_vkVoidFunction fn;
};
#define OMMX_HOOK(name, fn) \
  { name, reinterpret_cast<PFN_vkVoidFunction>(fn) }
template <size_t N>
PFN_vkVoidFunction findHook(const Hook (&hooks)[N], const char* name) {
  for (const Hook& h : hooks)
    if (std::strcmp(h.name, name) == 0) return h.fn;
  return nullptr;
}

// Hooks of acceleration_structures.cpp, shader_modules.cpp and
// ray_tracing_pipelines.cpp.
PFN_vkVoidFunction accelerationStructureHook(const char* name);
PFN_vkVoidFunction shaderModuleHook(const char* name);
PFN_vkVoidFunction rayTracingPipelineHook(const char* name);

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

// Command recording helpers (micromaps.cpp).
// A full memory barrier between the layer's work and whatever comes before
// and after it (the layer does not know how the application synchronised).
void barrier(DeviceData& d, VkCommandBuffer cb, bool host);
inline constexpr uint32_t kMaxGroups = 65535;  // maxComputeWorkGroupCount[0] minimum
inline constexpr uint32_t kPushBytes = 128;    // the layer pipelines' push-constant range
// Binds a layer pipeline and dispatches `groups` workgroups; blocks past
// 65535 go to the second dimension and the shaders skip the excess. The
// caller restores the application's state afterwards (restoreState).
template <class P>
void dispatch(DeviceData& d, VkCommandBuffer cb, LayerPipeline which, const P& push,
              uint32_t groups) {
  static_assert(sizeof(P) <= kPushBytes);
  if (groups == 0) return;
  d.vk.CmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, d.pipeline(which));
  d.vk.CmdPushConstants(cb, d.pipelineLayout, VK_SHADER_STAGE_COMPUTE_BIT, 0, sizeof(P), &push);
  const uint32_t x = groups < kMaxGroups ? groups : kMaxGroups;
  d.vk.CmdDispatch(cb, x, (groups + x - 1) / x, 1);
}
uint32_t groupsFor(uint64_t items, uint32_t perGroup);
void restoreState(DeviceData& d, VkCommandBuffer cb);  // caller holds mutex
void destroyLayerObjects(DeviceData& d);

}  // namespace ommx::layer
