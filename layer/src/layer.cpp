// VK_LAYER_OMMX_opacity_micromap: loader plumbing, advertising, device
// creation, and the translation of the extension's enumerants wherever they
// appear in core calls. The micromap commands are in micromaps.cpp.
#include "layer.h"
#include "chain_edit.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>

#include "ommx/core/micromap.h"
#include "ommx/core/vk_maintenance5.h"

namespace ommx::layer {
namespace {

std::shared_mutex gMapsMutex;
std::unordered_map<void*, std::unique_ptr<InstanceData>> gInstances;
std::unordered_map<void*, std::unique_ptr<DeviceData>> gDevices;

InstanceData* instanceData(const void* dispatchable) {
  std::shared_lock lock(gMapsMutex);
  auto it = gInstances.find(dispatchKey(dispatchable));
  return it == gInstances.end() ? nullptr : it->second.get();
}

bool forceEnabled() {
  const char* v = std::getenv("OMMX_LAYER_FORCE_ENABLE");
  return v && std::strcmp(v, "1") == 0;
}

// The reported maximum subdivision level: 12 unless OMMX_LAYER_MAX_SUBDIVISION_LEVEL
// asks for another one in [3, 15] (3 is the extension's minimum, 15 the
// emulation's maximum).
// lavapipe stores OpTraceRayKHR's flags word whole and answers
// IncomingRayFlagsKHR with it; other drivers are not known to (RADV masks
// it). OMMX_LAYER_DRIVER_KEEPS_RAY_FLAG_BITS=0/1 overrides, for testing.
bool keepsUnknownRayFlagBits(InstanceData& inst, VkPhysicalDevice pd) {
  if (const char* v = std::getenv("OMMX_LAYER_DRIVER_KEEPS_RAY_FLAG_BITS"); v && *v)
    return std::strcmp(v, "0") != 0;
  if (!inst.GetPhysicalDeviceProperties2) return false;
  VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &driver};
  inst.GetPhysicalDeviceProperties2(pd, &props);
  return driver.driverID == VK_DRIVER_ID_MESA_LLVMPIPE;
}

uint32_t maxSubdivisionLevel() {
  const char* v = std::getenv("OMMX_LAYER_MAX_SUBDIVISION_LEVEL");
  if (!v || !*v) return 12;
  char* end = nullptr;
  const long level = std::strtol(v, &end, 10);
  if (*end != '\0' || level < 3 || level > 15) {
    report(std::string("OMMX_LAYER_MAX_SUBDIVISION_LEVEL=") + v +
           " is not an integer in [3, 15]; using 12");
    return 12;
  }
  return uint32_t(level);
}

bool driverHasExtension(InstanceData& inst, VkPhysicalDevice pd) {
  uint32_t n = 0;
  inst.EnumerateDeviceExtensionProperties(pd, nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  inst.EnumerateDeviceExtensionProperties(pd, nullptr, &n, ext.data());
  for (const auto& e : ext)
    if (std::strcmp(e.extensionName, VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME) == 0) return true;
  return false;
}

bool driverHasAccelerationStructures(InstanceData& inst, VkPhysicalDevice pd) {
  uint32_t n = 0;
  inst.EnumerateDeviceExtensionProperties(pd, nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  inst.EnumerateDeviceExtensionProperties(pd, nullptr, &n, ext.data());
  for (const auto& e : ext)
    if (std::strcmp(e.extensionName, VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME) == 0)
      return true;
  return false;
}

// Whether the layer emulates the extension on this physical device.
bool emulates(InstanceData& inst, VkPhysicalDevice pd) {
  return forceEnabled() ||
         (!driverHasExtension(inst, pd) && driverHasAccelerationStructures(inst, pd));
}

// ---------------------------------------------------------------- instance

VKAPI_ATTR VkResult VKAPI_CALL CreateInstance(const VkInstanceCreateInfo* info,
                                              const VkAllocationCallbacks* allocator,
                                              VkInstance* instance) {
  auto* link = const_cast<VkLayerInstanceCreateInfo*>(findInChain<VkLayerInstanceCreateInfo>(
      info->pNext, VK_STRUCTURE_TYPE_LOADER_INSTANCE_CREATE_INFO));
  while (link && link->function != VK_LAYER_LINK_INFO)
    link = const_cast<VkLayerInstanceCreateInfo*>(findInChain<VkLayerInstanceCreateInfo>(
        link->pNext, VK_STRUCTURE_TYPE_LOADER_INSTANCE_CREATE_INFO));
  if (!link) return VK_ERROR_INITIALIZATION_FAILED;
  PFN_vkGetInstanceProcAddr gipa = link->u.pLayerInfo->pfnNextGetInstanceProcAddr;
  link->u.pLayerInfo = link->u.pLayerInfo->pNext;  // the next layer finds its own link
  auto create = reinterpret_cast<PFN_vkCreateInstance>(gipa(VK_NULL_HANDLE, "vkCreateInstance"));
  VkResult r = create(info, allocator, instance);
  if (r != VK_SUCCESS) return r;

  auto data = std::make_unique<InstanceData>();
  data->instance = *instance;
  data->apiVersion = info->pApplicationInfo && info->pApplicationInfo->apiVersion
                         ? info->pApplicationInfo->apiVersion
                         : VK_API_VERSION_1_0;
  data->nextGipa = gipa;
#define OMMX_LOAD(name) data->name = reinterpret_cast<PFN_vk##name>(gipa(*instance, "vk" #name));
  OMMX_LOAD(DestroyInstance)
  OMMX_LOAD(EnumerateDeviceExtensionProperties)
  OMMX_LOAD(GetPhysicalDeviceFeatures2)
  OMMX_LOAD(GetPhysicalDeviceProperties2)
  OMMX_LOAD(GetPhysicalDeviceMemoryProperties)
  OMMX_LOAD(GetPhysicalDeviceProperties)
  OMMX_LOAD(CreateDebugUtilsMessengerEXT)
  OMMX_LOAD(DestroyDebugUtilsMessengerEXT)
  OMMX_LOAD(SubmitDebugUtilsMessageEXT)
#undef OMMX_LOAD
  if (!data->GetPhysicalDeviceFeatures2)
    data->GetPhysicalDeviceFeatures2 = reinterpret_cast<PFN_vkGetPhysicalDeviceFeatures2>(
        gipa(*instance, "vkGetPhysicalDeviceFeatures2KHR"));
  if (!data->GetPhysicalDeviceProperties2)
    data->GetPhysicalDeviceProperties2 = reinterpret_cast<PFN_vkGetPhysicalDeviceProperties2>(
        gipa(*instance, "vkGetPhysicalDeviceProperties2KHR"));
  std::unique_lock lock(gMapsMutex);
  gInstances[dispatchKey(*instance)] = std::move(data);
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL DestroyInstance(VkInstance instance,
                                           const VkAllocationCallbacks* allocator) {
  std::unique_ptr<InstanceData> data;
  {
    std::unique_lock lock(gMapsMutex);
    auto it = gInstances.find(dispatchKey(instance));
    if (it == gInstances.end()) return;
    data = std::move(it->second);
    gInstances.erase(it);
  }
  data->DestroyInstance(instance, allocator);
}

VKAPI_ATTR VkResult VKAPI_CALL EnumerateDeviceExtensionProperties(VkPhysicalDevice pd,
                                                                  const char* layerName,
                                                                  uint32_t* count,
                                                                  VkExtensionProperties* props) {
  InstanceData* inst = instanceData(pd);
  VkExtensionProperties ours{};
  std::strcpy(ours.extensionName, VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME);
  ours.specVersion = VK_EXT_OPACITY_MICROMAP_SPEC_VERSION;
  if (layerName && std::strcmp(layerName, kLayerName) == 0) {
    if (!props) {
      *count = 1;
      return VK_SUCCESS;
    }
    if (*count < 1) return VK_INCOMPLETE;
    props[0] = ours;
    *count = 1;
    return VK_SUCCESS;
  }
  if (!inst) return VK_ERROR_INITIALIZATION_FAILED;
  if (layerName || !emulates(*inst, pd) || driverHasExtension(*inst, pd))
    return inst->EnumerateDeviceExtensionProperties(pd, layerName, count, props);
  uint32_t n = 0;
  VkResult r = inst->EnumerateDeviceExtensionProperties(pd, nullptr, &n, nullptr);
  if (r != VK_SUCCESS) return r;
  std::vector<VkExtensionProperties> all(n);
  r = inst->EnumerateDeviceExtensionProperties(pd, nullptr, &n, all.data());
  if (r < 0) return r;
  all.resize(n);
  all.push_back(ours);
  if (!props) {
    *count = uint32_t(all.size());
    return VK_SUCCESS;
  }
  const uint32_t copied = std::min<uint32_t>(*count, uint32_t(all.size()));
  std::memcpy(props, all.data(), copied * sizeof(VkExtensionProperties));
  *count = copied;
  return copied < all.size() ? VK_INCOMPLETE : VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL GetPhysicalDeviceFeatures2(VkPhysicalDevice pd,
                                                      VkPhysicalDeviceFeatures2* features) {
  InstanceData* inst = instanceData(pd);
  if (!emulates(*inst, pd)) return inst->GetPhysicalDeviceFeatures2(pd, features);
  // The driver (and a validation layer below) must not see the struct of an
  // extension the device lacks.
  ChainUnlink unlink(&features->pNext,
                     VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT);
  inst->GetPhysicalDeviceFeatures2(pd, features);
  unlink.restore();
  if (auto* f = const_cast<VkPhysicalDeviceOpacityMicromapFeaturesEXT*>(
          findInChain<VkPhysicalDeviceOpacityMicromapFeaturesEXT>(
              features->pNext, VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT))) {
    f->micromap = VK_TRUE;
    f->micromapCaptureReplay = VK_FALSE;
    f->micromapHostCommands = VK_FALSE;  // the host commands are not implemented
  }
  // Host and indirect acceleration-structure builds cannot run the layer's
  // TLAS prep or record what a BLAS build leaves for lowered shaders.
  if (auto* as = const_cast<VkPhysicalDeviceAccelerationStructureFeaturesKHR*>(
          findInChain<VkPhysicalDeviceAccelerationStructureFeaturesKHR>(
              features->pNext,
              VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR))) {
    as->accelerationStructureHostCommands = VK_FALSE;
    as->accelerationStructureIndirectBuild = VK_FALSE;
  }
}

VKAPI_ATTR void VKAPI_CALL GetPhysicalDeviceProperties2(VkPhysicalDevice pd,
                                                        VkPhysicalDeviceProperties2* props) {
  InstanceData* inst = instanceData(pd);
  if (!emulates(*inst, pd)) return inst->GetPhysicalDeviceProperties2(pd, props);
  ChainUnlink unlink(&props->pNext,
                     VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_PROPERTIES_EXT);
  inst->GetPhysicalDeviceProperties2(pd, props);
  unlink.restore();
  if (auto* p = const_cast<VkPhysicalDeviceOpacityMicromapPropertiesEXT*>(
          findInChain<VkPhysicalDeviceOpacityMicromapPropertiesEXT>(
              props->pNext, VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_PROPERTIES_EXT))) {
    p->maxOpacity2StateSubdivisionLevel = maxSubdivisionLevel();
    p->maxOpacity4StateSubdivisionLevel = maxSubdivisionLevel();
  }
}

// ------------------------------------------------------------------ device

PFN_vkVoidFunction deviceHook(const char* name);

VKAPI_ATTR VkResult VKAPI_CALL CreateDevice(VkPhysicalDevice pd, const VkDeviceCreateInfo* info,
                                            const VkAllocationCallbacks* allocator,
                                            VkDevice* device) {
  InstanceData* inst = instanceData(pd);
  auto* link = const_cast<VkLayerDeviceCreateInfo*>(findInChain<VkLayerDeviceCreateInfo>(
      info->pNext, VK_STRUCTURE_TYPE_LOADER_DEVICE_CREATE_INFO));
  while (link && link->function != VK_LAYER_LINK_INFO)
    link = const_cast<VkLayerDeviceCreateInfo*>(findInChain<VkLayerDeviceCreateInfo>(
        link->pNext, VK_STRUCTURE_TYPE_LOADER_DEVICE_CREATE_INFO));
  if (!inst || !link) return VK_ERROR_INITIALIZATION_FAILED;
  PFN_vkGetInstanceProcAddr gipa = link->u.pLayerInfo->pfnNextGetInstanceProcAddr;
  PFN_vkGetDeviceProcAddr gdpa = link->u.pLayerInfo->pfnNextGetDeviceProcAddr;
  link->u.pLayerInfo = link->u.pLayerInfo->pNext;  // the next layer finds its own link
  auto create = reinterpret_cast<PFN_vkCreateDevice>(gipa(inst->instance, "vkCreateDevice"));

  bool wantsExtension = false;
  for (uint32_t i = 0; i < info->enabledExtensionCount; ++i)
    wantsExtension |=
        std::strcmp(info->ppEnabledExtensionNames[i], VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME) == 0;
  const bool active = wantsExtension && emulates(*inst, pd);

  VkDeviceCreateInfo modified = *info;
  std::vector<const char*> extensions;
  VkPhysicalDeviceFeatures coreFeatures{};
  VkPhysicalDeviceVulkan12Features added12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  // The feature structures the layer changes are copies (chain_edit.h).
  ChainEdit edit(info->pNext, {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT,
                               VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
                               VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_BUFFER_DEVICE_ADDRESS_FEATURES,
                               VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES,
                               VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2});
  if (active) {
    // The emulation reads and writes through device addresses, with 64-bit
    // arithmetic and byte access at the ends of buffers.
    if (VK_API_VERSION_MINOR(inst->apiVersion) < 2 && VK_API_VERSION_MAJOR(inst->apiVersion) == 1) {
      reportFor(inst,
                "VK_LAYER_OMMX_opacity_micromap: the instance's apiVersion must be at least 1.2 "
                "(the emulation needs Vulkan 1.2 bufferDeviceAddress and storageBuffer8BitAccess)");
      return VK_ERROR_FEATURE_NOT_PRESENT;
    }
    VkPhysicalDeviceVulkan12Features has12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
    VkPhysicalDeviceFeatures2 has{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &has12};
    inst->GetPhysicalDeviceFeatures2(pd, &has);
    const char* missing = !has12.bufferDeviceAddress       ? "bufferDeviceAddress"
                          : !has12.storageBuffer8BitAccess ? "storageBuffer8BitAccess"
                          : !has.features.shaderInt64      ? "shaderInt64"
                                                           : nullptr;
    if (missing) {
      reportFor(inst, std::string("VK_LAYER_OMMX_opacity_micromap: the device lacks ") + missing +
                          ", which the micromap emulation needs");
      return VK_ERROR_FEATURE_NOT_PRESENT;
    }
    for (uint32_t i = 0; i < info->enabledExtensionCount; ++i)
      if (std::strcmp(info->ppEnabledExtensionNames[i], VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME))
        extensions.push_back(info->ppEnabledExtensionNames[i]);
    modified.enabledExtensionCount = uint32_t(extensions.size());
    modified.ppEnabledExtensionNames = extensions.data();

    // The driver does not know the micromap feature structure; it gets the
    // prerequisites enabled where the application left them off.
    edit.remove(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT);
    auto* app12 = edit.find<VkPhysicalDeviceVulkan12Features>(
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES);
    auto* appBda = edit.find<VkPhysicalDeviceBufferDeviceAddressFeatures>(
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_BUFFER_DEVICE_ADDRESS_FEATURES);
    auto* app8 = edit.find<VkPhysicalDevice8BitStorageFeatures>(
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES);
    modified.pNext = edit.head();
    if (app12) {
      app12->bufferDeviceAddress = VK_TRUE;
      app12->storageBuffer8BitAccess = VK_TRUE;
    } else if (appBda || app8) {
      // Individual structs: Vulkan12Features must not be added next to them.
      if (!appBda || !app8) {
        reportFor(inst,
                  "VK_LAYER_OMMX_opacity_micromap: enable bufferDeviceAddress and "
                  "storageBuffer8BitAccess (or chain VkPhysicalDeviceVulkan12Features); the "
                  "micromap emulation needs both");
        return VK_ERROR_FEATURE_NOT_PRESENT;
      }
      appBda->bufferDeviceAddress = VK_TRUE;
      app8->storageBuffer8BitAccess = VK_TRUE;
    } else {
      added12.bufferDeviceAddress = VK_TRUE;
      added12.storageBuffer8BitAccess = VK_TRUE;
      added12.pNext = const_cast<void*>(modified.pNext);
      modified.pNext = &added12;
    }
    if (auto* appFeatures2 =
            edit.find<VkPhysicalDeviceFeatures2>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2)) {
      appFeatures2->features.shaderInt64 = VK_TRUE;
    } else {
      if (info->pEnabledFeatures) coreFeatures = *info->pEnabledFeatures;
      coreFeatures.shaderInt64 = VK_TRUE;
      modified.pEnabledFeatures = &coreFeatures;
    }
  }
  VkResult r = create(pd, &modified, allocator, device);
  if (r != VK_SUCCESS) return r;

  auto data = std::make_unique<DeviceData>();
  data->device = *device;
  data->physicalDevice = pd;
  data->instance = inst;
  data->nextGdpa = gdpa;
  data->active = active;
  data->maxLevel = maxSubdivisionLevel();
  data->keepsUnknownRayFlagBits = !active || keepsUnknownRayFlagBits(*inst, pd);
  {
    VkPhysicalDeviceProperties props;
    inst->GetPhysicalDeviceProperties(pd, &props);
    data->validation = validationRules(*info, std::min(inst->apiVersion, props.apiVersion));
  }
  inst->GetPhysicalDeviceMemoryProperties(pd, &data->memory);
  auto load = [&](const char* name, const char* alias) {
    PFN_vkVoidFunction f = gdpa(*device, name);
    return f ? f : (alias ? gdpa(*device, alias) : nullptr);
  };
#define OMMX_LOAD(name)                                                      \
  data->vk.name = reinterpret_cast<PFN_vk##name>(load("vk" #name, nullptr)); \
  if (!data->vk.name)                                                        \
    data->vk.name = reinterpret_cast<PFN_vk##name>(                          \
        load((std::string("vk") + #name + "KHR").c_str(), nullptr));
  OMMX_LAYER_DEVICE_FUNCTIONS(OMMX_LOAD)
#undef OMMX_LOAD
  data->vk.CreateShadersEXT =
      reinterpret_cast<PFN_CreateShadersEXT>(load("vkCreateShadersEXT", nullptr));
  if (active) {
    if (VkResult rr = createRegistry(*data); rr != VK_SUCCESS) {
      reportFor(inst, "VK_LAYER_OMMX_opacity_micromap: the registry buffer could not be created");
      data->vk.DestroyDevice(*device, allocator);
      *device = VK_NULL_HANDLE;
      return rr;
    }
  }
  std::unique_lock lock(gMapsMutex);
  gDevices[dispatchKey(*device)] = std::move(data);
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL DestroyDevice(VkDevice device, const VkAllocationCallbacks* allocator) {
  std::unique_ptr<DeviceData> data;
  {
    std::unique_lock lock(gMapsMutex);
    auto it = gDevices.find(dispatchKey(device));
    if (it == gDevices.end()) return;
    data = std::move(it->second);
    gDevices.erase(it);
  }
  destroyLayerObjects(*data);
  data->vk.DestroyDevice(device, allocator);
}

// ------------------------------------------------------------ translation

// Buffer usage, as VkBufferCreateInfo::usage or, when chained, as
// VkBufferUsageFlags2CreateInfoKHR::usage (maintenance5), which replaces it;
// the micromap bits are the same in both.
constexpr vk5::BufferUsageFlags2 kMicromapUsage =
    vk5::kBufferUsage2MicromapBuildInputReadOnly | vk5::kBufferUsage2MicromapStorage;

// MICROMAP_BUILD_INPUT_READ_ONLY: the build shader reads it at a device
// address. MICROMAP_STORAGE: the layer's shaders read and write it and
// vkCmdUpdateBuffer writes headers. TRANSFER_DST: vkCmdCopyQueryPoolResults
// of a micromap query pool writes it from a shader.
vk5::BufferUsageFlags2 translateUsage(vk5::BufferUsageFlags2 usage) {
  constexpr vk5::BufferUsageFlags2 kShaderAccess =
      vk5::kBufferUsage2StorageBuffer | vk5::kBufferUsage2ShaderDeviceAddress;
  vk5::BufferUsageFlags2 out = usage & ~kMicromapUsage;
  if (usage & vk5::kBufferUsage2MicromapBuildInputReadOnly) out |= kShaderAccess;
  if (usage & vk5::kBufferUsage2MicromapStorage)
    out |= kShaderAccess | vk5::kBufferUsage2TransferSrc | vk5::kBufferUsage2TransferDst;
  if (usage & vk5::kBufferUsage2TransferDst) out |= kShaderAccess;
  return out;
}

// A buffer create info as the driver gets it: the usage translated where the
// application gave it (a copy of its chained usage structure, or of the
// create info). `usage` is the effective usage the driver sees.
struct DriverBufferInfo {
  VkBufferCreateInfo info;
  ChainEdit edit;
  vk5::BufferUsageFlags2 usage = 0;
  explicit DriverBufferInfo(const VkBufferCreateInfo& app)
      : info(app), edit(app.pNext, {vk5::kStructureTypeBufferUsageFlags2CreateInfo}) {
    if (auto* flags2 = edit.find<vk5::BufferUsageFlags2CreateInfo>(
            vk5::kStructureTypeBufferUsageFlags2CreateInfo)) {
      usage = flags2->usage = translateUsage(flags2->usage);
      info.pNext = edit.head();
      // Ignored by the driver once the chained flags are there; tools below
      // that predate maintenance5 (validation layers of 1.3.2xx headers)
      // then see the same usage instead of none.
      info.usage = VkBufferUsageFlags(usage & 0xFFFFFFFFu);
    } else {
      usage = translateUsage(app.usage);
      info.usage = VkBufferUsageFlags(usage);
    }
  }
};

VKAPI_ATTR VkResult VKAPI_CALL CreateBuffer(VkDevice device, const VkBufferCreateInfo* info,
                                            const VkAllocationCallbacks* allocator,
                                            VkBuffer* buffer) {
  DeviceData& d = *deviceData(device);
  DriverBufferInfo driver(*info);
  VkResult r = d.vk.CreateBuffer(device, &driver.info, allocator, buffer);
  if (r == VK_SUCCESS && (driver.usage & vk5::kBufferUsage2ShaderDeviceAddress)) {
    std::lock_guard lock(d.mutex);
    d.bufferSizes[*buffer] = info->size;
  }
  return r;
}

VKAPI_ATTR void VKAPI_CALL DestroyBuffer(VkDevice device, VkBuffer buffer,
                                         const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  {
    std::lock_guard lock(d.mutex);
    d.bufferSizes.erase(buffer);
    if (auto it = d.bufferAddresses.find(buffer); it != d.bufferAddresses.end()) {
      auto [lo, hi] = d.addressRanges.equal_range(it->second);
      for (auto r = lo; r != hi; ++r)
        if (r->second.second == buffer) {
          d.addressRanges.erase(r);
          break;
        }
      d.bufferAddresses.erase(it);
    }
  }
  d.vk.DestroyBuffer(device, buffer, allocator);
}

VKAPI_ATTR VkDeviceAddress VKAPI_CALL
GetBufferDeviceAddress(VkDevice device, const VkBufferDeviceAddressInfo* info) {
  DeviceData& d = *deviceData(device);
  const VkDeviceAddress address = d.vk.GetBufferDeviceAddress(device, info);
  std::lock_guard lock(d.mutex);
  if (address && !d.bufferAddresses.count(info->buffer)) {
    // Remembered so that builds can bound what they read at an address.
    auto size = d.bufferSizes.find(info->buffer);
    if (size != d.bufferSizes.end()) {
      d.bufferAddresses[info->buffer] = address;
      d.addressRanges.emplace(address, std::make_pair(address + size->second, info->buffer));
    }
  }
  return address;
}

VKAPI_ATTR void VKAPI_CALL GetDeviceBufferMemoryRequirements(
    VkDevice device, const VkDeviceBufferMemoryRequirements* info, VkMemoryRequirements2* reqs) {
  DeviceData& d = *deviceData(device);
  DriverBufferInfo create(*info->pCreateInfo);
  VkDeviceBufferMemoryRequirements modified = *info;
  modified.pCreateInfo = &create.info;
  d.vk.GetDeviceBufferMemoryRequirements(device, &modified, reqs);
}

// Every allocation may back a buffer the layer reads or writes by address
// (micromap storage, build inputs, query result destinations).
VKAPI_ATTR VkResult VKAPI_CALL AllocateMemory(VkDevice device, const VkMemoryAllocateInfo* info,
                                              const VkAllocationCallbacks* allocator,
                                              VkDeviceMemory* memory) {
  DeviceData& d = *deviceData(device);
  VkMemoryAllocateInfo modified = *info;
  ChainEdit edit(info->pNext, {VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO});
  VkMemoryAllocateFlagsInfo added{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO, info->pNext,
                                  VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT, 0};
  if (auto* flags =
          edit.find<VkMemoryAllocateFlagsInfo>(VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO)) {
    flags->flags |= VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT;
    modified.pNext = edit.head();
  } else {
    modified.pNext = &added;
  }
  return d.vk.AllocateMemory(device, &modified, allocator, memory);
}

// Sync2: the micromap build stage runs as compute, micromap accesses are
// shader storage accesses. A stage that reads micromaps in the driver's
// view (acceleration-structure builds) gets compute added, the stage the
// layer's own work on micromaps runs in, so that the translated access
// stays legal for the mask.
constexpr VkAccessFlags2 kMicromapAccess =
    VK_ACCESS_2_MICROMAP_READ_BIT_EXT | VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT;

bool needsTranslation(VkPipelineStageFlags2 stages, VkAccessFlags2 access) {
  return (stages & VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT) || (access & kMicromapAccess);
}
VkPipelineStageFlags2 translateStages(VkPipelineStageFlags2 stages, VkAccessFlags2 access) {
  if (!needsTranslation(stages, access)) return stages;
  return (stages & ~VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT) |
         VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT;
}
VkAccessFlags2 translateAccess(VkAccessFlags2 access) {
  VkAccessFlags2 out = access & ~kMicromapAccess;
  if (access & VK_ACCESS_2_MICROMAP_READ_BIT_EXT) out |= VK_ACCESS_2_SHADER_STORAGE_READ_BIT;
  if (access & VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT) out |= VK_ACCESS_2_SHADER_STORAGE_WRITE_BIT;
  return out;
}

// Any sync2 barrier (memory, buffer, image): stages first, from the
// untranslated access masks that say whether micromap work is involved.
template <class Barrier>
void translateBarrier(Barrier& b) {
  b.srcStageMask = translateStages(b.srcStageMask, b.srcAccessMask);
  b.dstStageMask = translateStages(b.dstStageMask, b.dstAccessMask);
  b.srcAccessMask = translateAccess(b.srcAccessMask);
  b.dstAccessMask = translateAccess(b.dstAccessMask);
}

// A VkDependencyInfo with translated masks, owning its arrays.
struct TranslatedDependency {
  VkDependencyInfo info;
  std::vector<VkMemoryBarrier2> memory;
  std::vector<VkBufferMemoryBarrier2> buffers;
  std::vector<VkImageMemoryBarrier2> images;
  explicit TranslatedDependency(const VkDependencyInfo& in) : info(in) {
    memory.assign(in.pMemoryBarriers, in.pMemoryBarriers + in.memoryBarrierCount);
    buffers.assign(in.pBufferMemoryBarriers,
                   in.pBufferMemoryBarriers + in.bufferMemoryBarrierCount);
    images.assign(in.pImageMemoryBarriers, in.pImageMemoryBarriers + in.imageMemoryBarrierCount);
    auto fix = [](auto& b) { translateBarrier(b); };
    for (auto& b : memory) fix(b);
    for (auto& b : buffers) fix(b);
    for (auto& b : images) fix(b);
    info.pMemoryBarriers = memory.data();
    info.pBufferMemoryBarriers = buffers.data();
    info.pImageMemoryBarriers = images.data();
  }
};

VKAPI_ATTR void VKAPI_CALL CmdPipelineBarrier2(VkCommandBuffer cb, const VkDependencyInfo* dep) {
  DeviceData& d = *deviceData(cb);
  TranslatedDependency t(*dep);
  d.vk.CmdPipelineBarrier2(cb, &t.info);
}

// A subpass dependency may carry its masks in a chained VkMemoryBarrier2
// (synchronization2), which then replaces the sync1 masks: translated in a
// copy of the dependencies and of their chains.
VKAPI_ATTR VkResult VKAPI_CALL CreateRenderPass2(VkDevice device,
                                                 const VkRenderPassCreateInfo2* info,
                                                 const VkAllocationCallbacks* allocator,
                                                 VkRenderPass* renderPass) {
  DeviceData& d = *deviceData(device);
  VkRenderPassCreateInfo2 modified = *info;
  std::vector<VkSubpassDependency2> dependencies(info->pDependencies,
                                                 info->pDependencies + info->dependencyCount);
  std::vector<std::unique_ptr<ChainEdit>> edits;
  for (VkSubpassDependency2& dep : dependencies) {
    edits.push_back(std::make_unique<ChainEdit>(
        dep.pNext, std::initializer_list<VkStructureType>{VK_STRUCTURE_TYPE_MEMORY_BARRIER_2}));
    auto* b = edits.back()->find<VkMemoryBarrier2>(VK_STRUCTURE_TYPE_MEMORY_BARRIER_2);
    if (!b) continue;
    translateBarrier(*b);
    dep.pNext = edits.back()->head();
  }
  modified.pDependencies = dependencies.data();
  return d.vk.CreateRenderPass2(device, &modified, allocator, renderPass);
}

VKAPI_ATTR void VKAPI_CALL CmdSetEvent2(VkCommandBuffer cb, VkEvent event,
                                        const VkDependencyInfo* dep) {
  DeviceData& d = *deviceData(cb);
  TranslatedDependency t(*dep);
  d.vk.CmdSetEvent2(cb, event, &t.info);
}

VKAPI_ATTR void VKAPI_CALL CmdWaitEvents2(VkCommandBuffer cb, uint32_t count, const VkEvent* events,
                                          const VkDependencyInfo* deps) {
  DeviceData& d = *deviceData(cb);
  std::vector<std::unique_ptr<TranslatedDependency>> owned;
  std::vector<VkDependencyInfo> infos;
  for (uint32_t i = 0; i < count; ++i) {
    owned.push_back(std::make_unique<TranslatedDependency>(deps[i]));
    infos.push_back(owned.back()->info);
  }
  d.vk.CmdWaitEvents2(cb, count, events, infos.data());
}

VKAPI_ATTR void VKAPI_CALL CmdWriteTimestamp2(VkCommandBuffer cb, VkPipelineStageFlags2 stage,
                                              VkQueryPool pool, uint32_t query) {
  DeviceData& d = *deviceData(cb);
  d.vk.CmdWriteTimestamp2(cb, translateStages(stage, 0), pool, query);
}

VKAPI_ATTR VkResult VKAPI_CALL QueueSubmit2(VkQueue queue, uint32_t count,
                                            const VkSubmitInfo2* submits, VkFence fence) {
  DeviceData& d = *deviceData(queue);
  std::vector<VkSubmitInfo2> infos(submits, submits + count);
  std::vector<std::vector<VkSemaphoreSubmitInfo>> semaphores;
  semaphores.reserve(2 * count);
  for (auto& s : infos) {
    auto fix = [&](uint32_t n, const VkSemaphoreSubmitInfo*& p) {
      semaphores.emplace_back(p, p + n);
      for (auto& sem : semaphores.back()) sem.stageMask = translateStages(sem.stageMask, 0);
      p = semaphores.back().data();
    };
    fix(s.waitSemaphoreInfoCount, s.pWaitSemaphoreInfos);
    fix(s.signalSemaphoreInfoCount, s.pSignalSemaphoreInfos);
  }
  return d.vk.QueueSubmit2(queue, count, infos.data(), fence);
}

// ------------------------------------------- command-buffer state tracking

VKAPI_ATTR VkResult VKAPI_CALL AllocateCommandBuffers(VkDevice device,
                                                      const VkCommandBufferAllocateInfo* info,
                                                      VkCommandBuffer* cbs) {
  DeviceData& d = *deviceData(device);
  VkResult r = d.vk.AllocateCommandBuffers(device, info, cbs);
  if (r != VK_SUCCESS) return r;
  std::lock_guard lock(d.mutex);
  for (uint32_t i = 0; i < info->commandBufferCount; ++i)
    d.commandBuffers[cbs[i]] = CommandBufferState{info->commandPool};
  return r;
}

VKAPI_ATTR void VKAPI_CALL FreeCommandBuffers(VkDevice device, VkCommandPool pool, uint32_t count,
                                              const VkCommandBuffer* cbs) {
  DeviceData& d = *deviceData(device);
  {
    std::lock_guard lock(d.mutex);
    for (uint32_t i = 0; i < count; ++i) d.commandBuffers.erase(cbs[i]);
  }
  d.vk.FreeCommandBuffers(device, pool, count, cbs);
}

VKAPI_ATTR void VKAPI_CALL DestroyCommandPool(VkDevice device, VkCommandPool pool,
                                              const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  {
    std::lock_guard lock(d.mutex);
    for (auto it = d.commandBuffers.begin(); it != d.commandBuffers.end();)
      it = it->second.pool == pool ? d.commandBuffers.erase(it) : std::next(it);
  }
  d.vk.DestroyCommandPool(device, pool, allocator);
}

VKAPI_ATTR VkResult VKAPI_CALL BeginCommandBuffer(VkCommandBuffer cb,
                                                  const VkCommandBufferBeginInfo* info) {
  DeviceData& d = *deviceData(cb);
  {
    std::lock_guard lock(d.mutex);
    CommandBufferState& s = d.commandBuffers[cb];
    s.computePipeline = VK_NULL_HANDLE;
    s.pushes.clear();
    s.pushBytes.clear();
  }
  return d.vk.BeginCommandBuffer(cb, info);
}

VKAPI_ATTR void VKAPI_CALL CmdBindPipeline(VkCommandBuffer cb, VkPipelineBindPoint bindPoint,
                                           VkPipeline pipeline) {
  DeviceData& d = *deviceData(cb);
  if (bindPoint == VK_PIPELINE_BIND_POINT_COMPUTE) {
    std::lock_guard lock(d.mutex);
    d.commandBuffers[cb].computePipeline = pipeline;
  }
  d.vk.CmdBindPipeline(cb, bindPoint, pipeline);
}

VKAPI_ATTR void VKAPI_CALL CmdPushConstants(VkCommandBuffer cb, VkPipelineLayout layout,
                                            VkShaderStageFlags stages, uint32_t offset,
                                            uint32_t size, const void* values) {
  DeviceData& d = *deviceData(cb);
  {
    std::lock_guard lock(d.mutex);
    CommandBufferState& s = d.commandBuffers[cb];
    if (s.pushBytes.size() < offset + size) s.pushBytes.resize(offset + size);
    std::memcpy(s.pushBytes.data() + offset, values, size);
    bool seen = false;
    for (const auto& p : s.pushes)
      seen |= p.layout == layout && p.stages == stages && p.offset == offset && p.size == size;
    if (!seen) s.pushes.push_back({layout, stages, offset, size});
  }
  d.vk.CmdPushConstants(cb, layout, stages, offset, size, values);
}

// ------------------------------------------------------ handle bookkeeping

// Debug names, tags and private data of the layer's own handles never reach
// the driver, which has never heard of them.
bool isLayerHandle(DeviceData& d, VkObjectType type, uint64_t handle) {
  if (!d.active) return false;
  std::lock_guard lock(d.mutex);
  if (type == VK_OBJECT_TYPE_MICROMAP_EXT) return true;
  return type == VK_OBJECT_TYPE_QUERY_POOL && d.queryPools.count(handle);
}

VKAPI_ATTR VkResult VKAPI_CALL
SetDebugUtilsObjectNameEXT(VkDevice device, const VkDebugUtilsObjectNameInfoEXT* info) {
  DeviceData& d = *deviceData(device);
  if (!isLayerHandle(d, info->objectType, info->objectHandle))
    return d.vk.SetDebugUtilsObjectNameEXT(device, info);
  std::lock_guard lock(d.mutex);
  d.objectNames[info->objectHandle] = info->pObjectName ? info->pObjectName : "";
  return VK_SUCCESS;
}

VKAPI_ATTR VkResult VKAPI_CALL SetDebugUtilsObjectTagEXT(VkDevice device,
                                                         const VkDebugUtilsObjectTagInfoEXT* info) {
  DeviceData& d = *deviceData(device);
  if (!isLayerHandle(d, info->objectType, info->objectHandle))
    return d.vk.SetDebugUtilsObjectTagEXT(device, info);
  return VK_SUCCESS;  // tags are for tools below the layer, which never see the handle
}

VKAPI_ATTR VkResult VKAPI_CALL SetPrivateData(VkDevice device, VkObjectType type, uint64_t handle,
                                              VkPrivateDataSlot slot, uint64_t value) {
  DeviceData& d = *deviceData(device);
  if (!isLayerHandle(d, type, handle))
    return d.vk.SetPrivateData(device, type, handle, slot, value);
  std::lock_guard lock(d.mutex);
  d.privateData[{uint64_t(slot), handle}] = value;
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL GetPrivateData(VkDevice device, VkObjectType type, uint64_t handle,
                                          VkPrivateDataSlot slot, uint64_t* value) {
  DeviceData& d = *deviceData(device);
  if (!isLayerHandle(d, type, handle))
    return d.vk.GetPrivateData(device, type, handle, slot, value);
  std::lock_guard lock(d.mutex);
  auto it = d.privateData.find({uint64_t(slot), handle});
  *value = it == d.privateData.end() ? 0 : it->second;
}

VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL GetDeviceProcAddr(VkDevice device, const char* name);

const Hook kDeviceHooks[] = {
    OMMX_HOOK("vkGetDeviceProcAddr", GetDeviceProcAddr),
    OMMX_HOOK("vkDestroyDevice", DestroyDevice),
    OMMX_HOOK("vkCreateBuffer", CreateBuffer),
    OMMX_HOOK("vkDestroyBuffer", DestroyBuffer),
    OMMX_HOOK("vkGetBufferDeviceAddress", GetBufferDeviceAddress),
    OMMX_HOOK("vkGetBufferDeviceAddressKHR", GetBufferDeviceAddress),
    OMMX_HOOK("vkGetBufferDeviceAddressEXT", GetBufferDeviceAddress),
    OMMX_HOOK("vkGetDeviceBufferMemoryRequirements", GetDeviceBufferMemoryRequirements),
    OMMX_HOOK("vkGetDeviceBufferMemoryRequirementsKHR", GetDeviceBufferMemoryRequirements),
    OMMX_HOOK("vkAllocateMemory", AllocateMemory),
    OMMX_HOOK("vkCmdPipelineBarrier2", CmdPipelineBarrier2),
    OMMX_HOOK("vkCreateRenderPass2", CreateRenderPass2),
    OMMX_HOOK("vkCreateRenderPass2KHR", CreateRenderPass2),
    OMMX_HOOK("vkCmdPipelineBarrier2KHR", CmdPipelineBarrier2),
    OMMX_HOOK("vkCmdSetEvent2", CmdSetEvent2),
    OMMX_HOOK("vkCmdSetEvent2KHR", CmdSetEvent2),
    OMMX_HOOK("vkCmdWaitEvents2", CmdWaitEvents2),
    OMMX_HOOK("vkCmdWaitEvents2KHR", CmdWaitEvents2),
    OMMX_HOOK("vkCmdWriteTimestamp2", CmdWriteTimestamp2),
    OMMX_HOOK("vkCmdWriteTimestamp2KHR", CmdWriteTimestamp2),
    OMMX_HOOK("vkQueueSubmit2", QueueSubmit2),
    OMMX_HOOK("vkQueueSubmit2KHR", QueueSubmit2),
    OMMX_HOOK("vkAllocateCommandBuffers", AllocateCommandBuffers),
    OMMX_HOOK("vkFreeCommandBuffers", FreeCommandBuffers),
    OMMX_HOOK("vkDestroyCommandPool", DestroyCommandPool),
    OMMX_HOOK("vkBeginCommandBuffer", BeginCommandBuffer),
    OMMX_HOOK("vkCmdBindPipeline", CmdBindPipeline),
    OMMX_HOOK("vkCmdPushConstants", CmdPushConstants),
    OMMX_HOOK("vkSetDebugUtilsObjectNameEXT", SetDebugUtilsObjectNameEXT),
    OMMX_HOOK("vkSetDebugUtilsObjectTagEXT", SetDebugUtilsObjectTagEXT),
    OMMX_HOOK("vkSetPrivateData", SetPrivateData),
    OMMX_HOOK("vkSetPrivateDataEXT", SetPrivateData),
    OMMX_HOOK("vkGetPrivateData", GetPrivateData),
    OMMX_HOOK("vkGetPrivateDataEXT", GetPrivateData),
};

PFN_vkVoidFunction deviceHook(const char* name) {
  if (PFN_vkVoidFunction f = findHook(kDeviceHooks, name)) return f;
  if (PFN_vkVoidFunction f = accelerationStructureHook(name)) return f;
  if (PFN_vkVoidFunction f = shaderModuleHook(name)) return f;
  if (PFN_vkVoidFunction f = rayTracingPipelineHook(name)) return f;
  return micromapHook(name);
}

VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL GetDeviceProcAddr(VkDevice device, const char* name) {
  DeviceData* d = deviceData(device);
  if (!d) return nullptr;
  if (d->active) {
    // A hook whose next function the device lacks is not offered (e.g. a
    // KHR alias on a device without the extension), except the micromap
    // entry points, which the layer provides by itself.
    PFN_vkVoidFunction hook = deviceHook(name);
    if (hook && (micromapHook(name) || d->nextGdpa(device, name))) return hook;
  }
  return d->nextGdpa(device, name);
}

// Counted so that the layer's errors go where the application listens.
VKAPI_ATTR VkResult VKAPI_CALL CreateDebugUtilsMessengerEXT(
    VkInstance instance, const VkDebugUtilsMessengerCreateInfoEXT* info,
    const VkAllocationCallbacks* allocator, VkDebugUtilsMessengerEXT* messenger) {
  InstanceData* inst = instanceData(instance);
  VkResult r = inst->CreateDebugUtilsMessengerEXT(instance, info, allocator, messenger);
  if (r == VK_SUCCESS) ++inst->messengers;
  return r;
}

VKAPI_ATTR void VKAPI_CALL DestroyDebugUtilsMessengerEXT(VkInstance instance,
                                                         VkDebugUtilsMessengerEXT messenger,
                                                         const VkAllocationCallbacks* allocator) {
  InstanceData* inst = instanceData(instance);
  if (messenger && inst->messengers > 0) --inst->messengers;
  inst->DestroyDebugUtilsMessengerEXT(instance, messenger, allocator);
}

VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL GetInstanceProcAddr(VkInstance instance, const char* name);

const Hook kInstanceHooks[] = {
    OMMX_HOOK("vkCreateDebugUtilsMessengerEXT", CreateDebugUtilsMessengerEXT),
    OMMX_HOOK("vkDestroyDebugUtilsMessengerEXT", DestroyDebugUtilsMessengerEXT),
    OMMX_HOOK("vkGetInstanceProcAddr", GetInstanceProcAddr),
    OMMX_HOOK("vkCreateInstance", CreateInstance),
    OMMX_HOOK("vkDestroyInstance", DestroyInstance),
    OMMX_HOOK("vkCreateDevice", CreateDevice),
    OMMX_HOOK("vkEnumerateDeviceExtensionProperties", EnumerateDeviceExtensionProperties),
    OMMX_HOOK("vkGetPhysicalDeviceFeatures2", GetPhysicalDeviceFeatures2),
    OMMX_HOOK("vkGetPhysicalDeviceFeatures2KHR", GetPhysicalDeviceFeatures2),
    OMMX_HOOK("vkGetPhysicalDeviceProperties2", GetPhysicalDeviceProperties2),
    OMMX_HOOK("vkGetPhysicalDeviceProperties2KHR", GetPhysicalDeviceProperties2),
    OMMX_HOOK("vkGetDeviceProcAddr", GetDeviceProcAddr),
};

VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL GetInstanceProcAddr(VkInstance instance,
                                                             const char* name) {
  if (PFN_vkVoidFunction f = findHook(kInstanceHooks, name)) return f;
  // The loader fills the device table's debug-utils entries (instance
  // extension commands) through vkGetInstanceProcAddr; these hooks forward
  // on devices where the layer is inactive.
  if (std::strcmp(name, "vkSetDebugUtilsObjectNameEXT") == 0)
    return reinterpret_cast<PFN_vkVoidFunction>(SetDebugUtilsObjectNameEXT);
  if (std::strcmp(name, "vkSetDebugUtilsObjectTagEXT") == 0)
    return reinterpret_cast<PFN_vkVoidFunction>(SetDebugUtilsObjectTagEXT);
  InstanceData* inst = instance ? instanceData(instance) : nullptr;
  return inst ? inst->nextGipa(instance, name) : nullptr;
}

}  // namespace

void report(const std::string& message) { std::fprintf(stderr, "%s\n", message.c_str()); }

void reportFor(DeviceData& d, const std::string& message,
               VkDebugUtilsMessageSeverityFlagBitsEXT severity) {
  reportFor(d.instance, message, severity);
}

void reportFor(InstanceData* inst, const std::string& message,
               VkDebugUtilsMessageSeverityFlagBitsEXT severity) {
  if (!inst || inst->messengers == 0 || !inst->SubmitDebugUtilsMessageEXT) return report(message);
  VkDebugUtilsMessengerCallbackDataEXT data{
      VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CALLBACK_DATA_EXT};
  data.pMessageIdName = kLayerName;
  data.pMessage = message.c_str();
  inst->SubmitDebugUtilsMessageEXT(inst->instance, severity,
                                   VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT, &data);
}

DeviceData* deviceData(const void* dispatchable) {
  std::shared_lock lock(gMapsMutex);
  auto it = gDevices.find(dispatchKey(dispatchable));
  return it == gDevices.end() ? nullptr : it->second.get();
}

VkDeviceSize DeviceData::availableAt(VkDeviceAddress address) const {
  // Buffers may alias; the largest extent of any buffer containing the
  // address is still inside memory the application owns.
  VkDeviceSize best = 0;
  for (auto it = addressRanges.upper_bound(address); it != addressRanges.begin();) {
    --it;
    if (it->second.first > address) best = std::max(best, it->second.first - address);
  }
  return best;
}

}  // namespace ommx::layer

// The version script exports exactly these; hidden visibility keeps the rest local.
#define OMMX_EXPORT __attribute__((visibility("default")))

extern "C" {
using namespace ommx::layer;

OMMX_EXPORT VKAPI_ATTR VkResult VKAPI_CALL
vkNegotiateLoaderLayerInterfaceVersion(VkNegotiateLayerInterface* v) {
  if (!v || v->sType != LAYER_NEGOTIATE_INTERFACE_STRUCT) return VK_ERROR_INITIALIZATION_FAILED;
  if (v->loaderLayerInterfaceVersion < 2) return VK_ERROR_INITIALIZATION_FAILED;
  v->loaderLayerInterfaceVersion = 2;
  v->pfnGetInstanceProcAddr = GetInstanceProcAddr;
  v->pfnGetDeviceProcAddr = GetDeviceProcAddr;
  v->pfnGetPhysicalDeviceProcAddr = nullptr;
  return VK_SUCCESS;
}

OMMX_EXPORT VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL vkGetInstanceProcAddr(VkInstance instance,
                                                                           const char* name) {
  return GetInstanceProcAddr(instance, name);
}

OMMX_EXPORT VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL vkGetDeviceProcAddr(VkDevice device,
                                                                         const char* name) {
  return GetDeviceProcAddr(device, name);
}
}
