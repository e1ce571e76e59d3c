// Loader plumbing: the interface negotiation and the three exported
// functions, vkGetInstanceProcAddr and vkGetDeviceProcAddr answering from
// the entry-point lists (entry_points.h), instance creation and
// destruction, the per-instance and per-device state by dispatch key, and
// the layer's messages (through the application's debug-utils messengers,
// which are counted here).
#include <cstdio>
#include <cstring>

#include "layer.h"
#include "settings.h"

namespace ommx::layer {
namespace {

std::shared_mutex gMapsMutex;
std::unordered_map<void*, std::unique_ptr<InstanceData>> gInstances;
std::unordered_map<void*, std::unique_ptr<DeviceData>> gDevices;

}  // namespace

InstanceData* instanceData(const void* dispatchable) {
  std::shared_lock lock(gMapsMutex);
  auto it = gInstances.find(dispatchKey(dispatchable));
  return it == gInstances.end() ? nullptr : it->second.get();
}

DeviceData* deviceData(const void* dispatchable) {
  std::shared_lock lock(gMapsMutex);
  auto it = gDevices.find(dispatchKey(dispatchable));
  return it == gDevices.end() ? nullptr : it->second.get();
}

void addDevice(std::unique_ptr<DeviceData> data) {
  std::unique_lock lock(gMapsMutex);
  void* key = dispatchKey(data->device);
  gDevices[key] = std::move(data);
}

std::unique_ptr<DeviceData> takeDevice(VkDevice device) {
  std::unique_lock lock(gMapsMutex);
  auto it = gDevices.find(dispatchKey(device));
  if (it == gDevices.end()) return nullptr;
  std::unique_ptr<DeviceData> data = std::move(it->second);
  gDevices.erase(it);
  return data;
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
  // Settings are read once, for the instance's lifetime (settings.h).
  std::vector<std::string> settingMessages;
  Settings settings = readSettings(*info, settingMessages);
  reportInstanceMessages(*info, settingMessages);
  auto create = reinterpret_cast<PFN_vkCreateInstance>(gipa(VK_NULL_HANDLE, "vkCreateInstance"));
  VkResult r = create(info, allocator, instance);
  if (r != VK_SUCCESS) return r;

  auto data = std::make_unique<InstanceData>();
  data->instance = *instance;
  data->apiVersion = info->pApplicationInfo && info->pApplicationInfo->apiVersion
                         ? info->pApplicationInfo->apiVersion
                         : VK_API_VERSION_1_0;
  data->nextGipa = gipa;
  data->settings = settings;
  loadInstanceDispatch(*data, *instance, gipa);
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

// ------------------------------------------------------------ proc addrs

VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL GetDeviceProcAddr(VkDevice device, const char* name) {
  DeviceData* d = deviceData(device);
  if (!d) return nullptr;
  if (d->active) {
    // A hook whose next function the device lacks is not offered (e.g. a
    // KHR alias on a device without the extension), except the entry
    // points the layer provides by itself (the micromap commands).
    const EntryPoint* e = findDeviceEntryPoint(name);
    if (e && (e->provided || d->nextGdpa(device, name))) return e->hook;
  }
  return d->nextGdpa(device, name);
}

VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL GetInstanceProcAddr(VkInstance instance,
                                                             const char* name) {
  if (const EntryPoint* e = findInstanceEntryPoint(name)) return e->hook;
  // The loader fills the device table's debug-utils entries (instance
  // extension commands) through vkGetInstanceProcAddr; these hooks forward
  // on devices where the layer is inactive.
  if (std::strcmp(name, "vkSetDebugUtilsObjectNameEXT") == 0 ||
      std::strcmp(name, "vkSetDebugUtilsObjectTagEXT") == 0)
    return findDeviceEntryPoint(name)->hook;
  InstanceData* inst = instance ? instanceData(instance) : nullptr;
  return inst ? inst->nextGipa(instance, name) : nullptr;
}

// ---------------------------------------------------------------- messages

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
