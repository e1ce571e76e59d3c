// Which devices the layer emulates VK_EXT_opacity_micromap on, what it
// advertises there (the extension, its features and properties), and
// device creation and destruction: the prerequisites checked, the
// extension and feature structures the driver gets instead of the
// application's, the dispatch table loaded and the device's state made.
#include <algorithm>
#include <cstdlib>
#include <cstring>

#include "chain_edit.h"
#include "layer.h"
#include "layer_work.h"

namespace ommx::layer {
namespace {

// Whether the driver keeps ray-flag bits it does not know from
// OpTraceRayKHR to IncomingRayFlagsKHR (DeviceData::keepsUnknownRayFlagBits).
// lavapipe stores OpTraceRayKHR's flags word whole and answers
// IncomingRayFlagsKHR with it; other drivers are not known to (RADV masks
// it). The driver_keeps_ray_flag_bits setting overrides, for testing.
bool keepsUnknownRayFlagBits(InstanceData& inst, VkPhysicalDevice pd) {
  if (inst.settings.driverKeepsRayFlagBits) return *inst.settings.driverKeepsRayFlagBits;
  if (!inst.GetPhysicalDeviceProperties2) return false;
  VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &driver};
  inst.GetPhysicalDeviceProperties2(pd, &props);
  return driver.driverID == VK_DRIVER_ID_MESA_LLVMPIPE;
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
  return inst.settings.forceEnable ||
         (!driverHasExtension(inst, pd) && driverHasAccelerationStructures(inst, pd));
}

}  // namespace

// ------------------------------------------------------------- advertising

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
    p->maxOpacity2StateSubdivisionLevel = inst->settings.maxSubdivisionLevel;
    p->maxOpacity4StateSubdivisionLevel = inst->settings.maxSubdivisionLevel;
  }
}

// ------------------------------------------------------------------ device

namespace {

// The emulation reads and writes through device addresses, with 64-bit
// arithmetic and byte access at the ends of buffers: an instance of 1.2 or
// later and a device with bufferDeviceAddress, storageBuffer8BitAccess and
// shaderInt64.
VkResult checkPrerequisites(InstanceData* inst, VkPhysicalDevice pd) {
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
  return VK_SUCCESS;
}

// The create info the driver gets on an active device, owning what it
// points at: the extension list without VK_EXT_opacity_micromap, and the
// feature structures without the micromap one and with the prerequisites
// enabled where the application left them off. The feature structures the
// layer changes are copies (chain_edit.h).
struct DriverDeviceInfo {
  VkDeviceCreateInfo info;
  std::vector<const char*> extensions;
  VkPhysicalDeviceFeatures coreFeatures{};
  VkPhysicalDeviceVulkan12Features added12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  ChainEdit edit;

  explicit DriverDeviceInfo(const VkDeviceCreateInfo& app)
      : info(app),
        edit(app.pNext, {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT,
                         VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
                         VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_BUFFER_DEVICE_ADDRESS_FEATURES,
                         VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES,
                         VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2}) {}
  DriverDeviceInfo(const DriverDeviceInfo&) = delete;
  DriverDeviceInfo& operator=(const DriverDeviceInfo&) = delete;

  // Refuses (VK_ERROR_FEATURE_NOT_PRESENT) individual feature structures
  // that enable only one of the two 1.2 prerequisites.
  VkResult editForEmulation(InstanceData* inst, const VkDeviceCreateInfo& app) {
    for (uint32_t i = 0; i < app.enabledExtensionCount; ++i)
      if (std::strcmp(app.ppEnabledExtensionNames[i], VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME))
        extensions.push_back(app.ppEnabledExtensionNames[i]);
    info.enabledExtensionCount = uint32_t(extensions.size());
    info.ppEnabledExtensionNames = extensions.data();

    // The driver does not know the micromap feature structure.
    edit.remove(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT);
    auto* app12 = edit.find<VkPhysicalDeviceVulkan12Features>(
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES);
    auto* appBda = edit.find<VkPhysicalDeviceBufferDeviceAddressFeatures>(
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_BUFFER_DEVICE_ADDRESS_FEATURES);
    auto* app8 = edit.find<VkPhysicalDevice8BitStorageFeatures>(
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES);
    info.pNext = edit.head();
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
      added12.pNext = const_cast<void*>(info.pNext);
      info.pNext = &added12;
    }
    if (auto* appFeatures2 =
            edit.find<VkPhysicalDeviceFeatures2>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2)) {
      appFeatures2->features.shaderInt64 = VK_TRUE;
    } else {
      if (app.pEnabledFeatures) coreFeatures = *app.pEnabledFeatures;
      coreFeatures.shaderInt64 = VK_TRUE;
      info.pEnabledFeatures = &coreFeatures;
    }
    return VK_SUCCESS;
  }
};

bool enablesExtension(const VkDeviceCreateInfo& info) {
  for (uint32_t i = 0; i < info.enabledExtensionCount; ++i)
    if (std::strcmp(info.ppEnabledExtensionNames[i], VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME) == 0)
      return true;
  return false;
}

// The state of a created device: what the layer learns of the physical
// device and the application's create info, and the next layer's functions.
std::unique_ptr<DeviceData> makeDeviceData(InstanceData* inst, VkPhysicalDevice pd,
                                           const VkDeviceCreateInfo& info, VkDevice device,
                                           PFN_vkGetDeviceProcAddr gdpa, bool active) {
  auto data = std::make_unique<DeviceData>();
  data->device = device;
  data->physicalDevice = pd;
  data->instance = inst;
  data->nextGdpa = gdpa;
  data->active = active;
  data->maxLevel = inst->settings.maxSubdivisionLevel;
  data->keepsUnknownRayFlagBits = !active || keepsUnknownRayFlagBits(*inst, pd);
  VkPhysicalDeviceProperties props;
  inst->GetPhysicalDeviceProperties(pd, &props);
  data->validation = validationRules(info, std::min(inst->apiVersion, props.apiVersion));
  inst->GetPhysicalDeviceMemoryProperties(pd, &data->memory);
  loadDeviceDispatch(data->vk, device, gdpa);
  return data;
}

}  // namespace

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

  const bool active = enablesExtension(*info) && emulates(*inst, pd);
  DriverDeviceInfo driver(*info);
  if (active) {
    if (VkResult r = checkPrerequisites(inst, pd); r != VK_SUCCESS) return r;
    if (VkResult r = driver.editForEmulation(inst, *info); r != VK_SUCCESS) return r;
  }
  VkResult r = create(pd, &driver.info, allocator, device);
  if (r != VK_SUCCESS) return r;

  std::unique_ptr<DeviceData> data = makeDeviceData(inst, pd, *info, *device, gdpa, active);
  if (active) {
    if (VkResult rr = createRegistry(*data); rr != VK_SUCCESS) {
      reportFor(inst, "VK_LAYER_OMMX_opacity_micromap: the registry buffer could not be created");
      data->vk.DestroyDevice(*device, allocator);
      *device = VK_NULL_HANDLE;
      return rr;
    }
  }
  addDevice(std::move(data));
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL DestroyDevice(VkDevice device, const VkAllocationCallbacks* allocator) {
  std::unique_ptr<DeviceData> data = takeDevice(device);
  if (!data) return;
  destroyLayerObjects(*data);
  data->vk.DestroyDevice(device, allocator);
}

}  // namespace ommx::layer
