// VK_LAYER_OMMX_opacity_micromap: every Vulkan entry point the layer hooks or
// calls down to, in one list per level. From these lists come the dispatch
// tables (DeviceDispatch, InstanceData's functions) and their loading, the
// declarations of the hook functions (each defined in the file of its
// concern), and the name lookup vkGetDeviceProcAddr and
// vkGetInstanceProcAddr answer from (entry_points.cpp).
//
// An entry is one of
//   PROVIDED(name)     the layer implements it by itself and offers it even
//                      where the next layer lacks it (the micromap commands,
//                      the loader plumbing); no dispatch slot.
//   HOOKED(name)       the layer's function stands in for the next layer's,
//                      offered only where the next layer has it; the
//                      dispatch slot holds the next layer's.
//   CALLED(name)       only called down: a dispatch slot, no hook.
//   ALIAS(alias, name) another name of the hooked `name` (KHR/EXT names of
//                      promoted commands): the same hook under that name,
//                      and the name `name`'s slot is loaded by when the
//                      next layer lacks `name` itself (aliases are tried in
//                      list order).
// Names are without the "vk" prefix; the function types are PFN_vk<name>.
#pragma once

#include <vulkan/vulkan.h>

#include <type_traits>

#include "shader_object.h"

namespace ommx::layer {

// vkCreateShadersEXT's function type, which the headers predate
// (shader_object.h); PFN_vk<name> for the lists.
using PFN_vkCreateShadersEXT = PFN_CreateShadersEXT;

// One function a line (clang-format cannot settle on a macro list).
// clang-format off
#define OMMX_DEVICE_ENTRY_POINTS(PROVIDED, HOOKED, CALLED, ALIAS) \
  /* loader plumbing (loader.cpp) */ \
  PROVIDED(GetDeviceProcAddr) \
  /* device creation (device.cpp) */ \
  HOOKED(DestroyDevice) \
  /* structure translation (translation.cpp) */ \
  HOOKED(CreateBuffer) \
  HOOKED(DestroyBuffer) \
  HOOKED(GetBufferDeviceAddress) \
  ALIAS(GetBufferDeviceAddressKHR, GetBufferDeviceAddress) \
  ALIAS(GetBufferDeviceAddressEXT, GetBufferDeviceAddress) \
  HOOKED(GetDeviceBufferMemoryRequirements) \
  ALIAS(GetDeviceBufferMemoryRequirementsKHR, GetDeviceBufferMemoryRequirements) \
  HOOKED(AllocateMemory) \
  HOOKED(CmdPipelineBarrier2) \
  ALIAS(CmdPipelineBarrier2KHR, CmdPipelineBarrier2) \
  HOOKED(CmdSetEvent2) \
  ALIAS(CmdSetEvent2KHR, CmdSetEvent2) \
  HOOKED(CmdWaitEvents2) \
  ALIAS(CmdWaitEvents2KHR, CmdWaitEvents2) \
  HOOKED(CmdWriteTimestamp2) \
  ALIAS(CmdWriteTimestamp2KHR, CmdWriteTimestamp2) \
  HOOKED(QueueSubmit2) \
  ALIAS(QueueSubmit2KHR, QueueSubmit2) \
  HOOKED(CreateRenderPass2) \
  ALIAS(CreateRenderPass2KHR, CreateRenderPass2) \
  /* command-buffer state tracking (command_buffers.cpp) */ \
  HOOKED(AllocateCommandBuffers) \
  HOOKED(FreeCommandBuffers) \
  HOOKED(DestroyCommandPool) \
  HOOKED(BeginCommandBuffer) \
  HOOKED(CmdBindPipeline) \
  HOOKED(CmdPushConstants) \
  /* handle bookkeeping (handles.cpp) */ \
  HOOKED(SetDebugUtilsObjectNameEXT) \
  HOOKED(SetDebugUtilsObjectTagEXT) \
  HOOKED(SetPrivateData) \
  ALIAS(SetPrivateDataEXT, SetPrivateData) \
  HOOKED(GetPrivateData) \
  ALIAS(GetPrivateDataEXT, GetPrivateData) \
  /* micromaps and their query pools (micromaps.cpp) */ \
  PROVIDED(CreateMicromapEXT) \
  PROVIDED(DestroyMicromapEXT) \
  PROVIDED(GetMicromapBuildSizesEXT) \
  PROVIDED(GetDeviceMicromapCompatibilityEXT) \
  PROVIDED(CmdBuildMicromapsEXT) \
  PROVIDED(CmdCopyMicromapEXT) \
  PROVIDED(CmdCopyMicromapToMemoryEXT) \
  PROVIDED(CmdCopyMemoryToMicromapEXT) \
  PROVIDED(CmdWriteMicromapsPropertiesEXT) \
  PROVIDED(BuildMicromapsEXT) \
  PROVIDED(CopyMicromapEXT) \
  PROVIDED(CopyMicromapToMemoryEXT) \
  PROVIDED(CopyMemoryToMicromapEXT) \
  PROVIDED(WriteMicromapsPropertiesEXT) \
  HOOKED(CreateQueryPool) \
  HOOKED(DestroyQueryPool) \
  HOOKED(GetQueryPoolResults) \
  HOOKED(CmdResetQueryPool) \
  HOOKED(ResetQueryPool) \
  ALIAS(ResetQueryPoolEXT, ResetQueryPool) \
  HOOKED(CmdCopyQueryPoolResults) \
  /* acceleration structures (acceleration_structures.cpp) */ \
  HOOKED(CreateAccelerationStructureKHR) \
  HOOKED(DestroyAccelerationStructureKHR) \
  HOOKED(GetAccelerationStructureBuildSizesKHR) \
  HOOKED(CmdBuildAccelerationStructuresKHR) \
  HOOKED(CmdCopyAccelerationStructureKHR) \
  HOOKED(CmdCopyMemoryToAccelerationStructureKHR) \
  HOOKED(BuildAccelerationStructuresKHR) \
  HOOKED(CmdBuildAccelerationStructuresIndirectKHR) \
  /* shader lowering (shader_modules.cpp) */ \
  HOOKED(CreateShaderModule) \
  HOOKED(DestroyShaderModule) \
  HOOKED(CreateComputePipelines) \
  HOOKED(CreateGraphicsPipelines) \
  HOOKED(CreateShadersEXT) \
  /* ray tracing pipelines (ray_tracing_pipelines.cpp) */ \
  HOOKED(CreateRayTracingPipelinesKHR) \
  HOOKED(DestroyPipeline) \
  /* called down only: the layer's own objects and work */ \
  CALLED(GetBufferMemoryRequirements) \
  CALLED(FreeMemory) \
  CALLED(BindBufferMemory) \
  CALLED(MapMemory) \
  CALLED(UnmapMemory) \
  CALLED(CreatePipelineLayout) \
  CALLED(DestroyPipelineLayout) \
  CALLED(CmdDispatch) \
  CALLED(CmdPipelineBarrier) \
  CALLED(CmdUpdateBuffer) \
  CALLED(CmdFillBuffer) \
  CALLED(CmdCopyBuffer) \
  CALLED(ResetCommandPool) \
  CALLED(GetAccelerationStructureDeviceAddressKHR) \
  CALLED(CmdCopyAccelerationStructureToMemoryKHR)

#define OMMX_INSTANCE_ENTRY_POINTS(PROVIDED, HOOKED, CALLED, ALIAS) \
  /* loader plumbing (loader.cpp) */ \
  PROVIDED(GetInstanceProcAddr) \
  PROVIDED(GetDeviceProcAddr) \
  PROVIDED(CreateInstance) \
  HOOKED(DestroyInstance) \
  HOOKED(CreateDebugUtilsMessengerEXT) \
  HOOKED(DestroyDebugUtilsMessengerEXT) \
  CALLED(SubmitDebugUtilsMessageEXT) \
  /* advertising and device creation (device.cpp) */ \
  PROVIDED(CreateDevice) \
  HOOKED(EnumerateDeviceExtensionProperties) \
  HOOKED(GetPhysicalDeviceFeatures2) \
  ALIAS(GetPhysicalDeviceFeatures2KHR, GetPhysicalDeviceFeatures2) \
  HOOKED(GetPhysicalDeviceProperties2) \
  ALIAS(GetPhysicalDeviceProperties2KHR, GetPhysicalDeviceProperties2) \
  CALLED(GetPhysicalDeviceMemoryProperties) \
  CALLED(GetPhysicalDeviceProperties)
// clang-format on

// Expansion helpers for the lists.
#define OMMX_ENTRY_IGNORE(...)
#define OMMX_ENTRY_IGNORE_ALIAS(alias, name)

// The hook functions, in the files named in the lists.
#define OMMX_DECLARE_HOOK(name) std::remove_pointer_t<PFN_vk##name> name;
OMMX_DEVICE_ENTRY_POINTS(OMMX_DECLARE_HOOK, OMMX_DECLARE_HOOK, OMMX_ENTRY_IGNORE,
                         OMMX_ENTRY_IGNORE_ALIAS)
OMMX_INSTANCE_ENTRY_POINTS(OMMX_DECLARE_HOOK, OMMX_DECLARE_HOOK, OMMX_ENTRY_IGNORE,
                           OMMX_ENTRY_IGNORE_ALIAS)
#undef OMMX_DECLARE_HOOK

// The next layer's functions: a member per HOOKED and CALLED entry.
#define OMMX_DISPATCH_SLOT(name) PFN_vk##name name = nullptr;
#define OMMX_DISPATCH_SLOTS(LIST) \
  LIST(OMMX_ENTRY_IGNORE, OMMX_DISPATCH_SLOT, OMMX_DISPATCH_SLOT, OMMX_ENTRY_IGNORE_ALIAS)

struct DeviceDispatch {
  OMMX_DISPATCH_SLOTS(OMMX_DEVICE_ENTRY_POINTS)
};
struct InstanceDispatch {
  OMMX_DISPATCH_SLOTS(OMMX_INSTANCE_ENTRY_POINTS)
};

// Fills a table from the next layer, each slot by its name or else by its
// aliases.
void loadDeviceDispatch(DeviceDispatch& vk, VkDevice device, PFN_vkGetDeviceProcAddr gdpa);
void loadInstanceDispatch(InstanceDispatch& vk, VkInstance instance,
                          PFN_vkGetInstanceProcAddr gipa);

// A hook by its Vulkan name ("vkCreateBuffer", an alias's name included).
struct EntryPoint {
  const char* name;
  PFN_vkVoidFunction hook;
  bool provided;  // offered even where the next layer lacks `name`
};
const EntryPoint* findDeviceEntryPoint(const char* name);
const EntryPoint* findInstanceEntryPoint(const char* name);

}  // namespace ommx::layer
