// Handle bookkeeping: debug names, tags and private data of the layer's own
// handles (VkMicromapEXT, the micromap query pools), which never reach the
// driver; private data of any other handle goes down.
#include <iterator>

#include "layer.h"

namespace ommx::layer {
namespace {

// Debug names, tags and private data of the layer's own handles never reach
// the driver, which has never heard of them.
bool isLayerHandle(DeviceData& d, VkObjectType type, uint64_t handle) {
  if (!d.active) return false;
  std::lock_guard lock(d.mutex);
  if (type == VK_OBJECT_TYPE_MICROMAP_EXT) return true;
  return type == VK_OBJECT_TYPE_QUERY_POOL && d.queryPools.count(handle);
}

}  // namespace

void forgetLayerHandle(DeviceData& d, uint64_t handle) {
  for (auto it = d.privateData.begin(); it != d.privateData.end();)
    it = it->first.second == handle ? d.privateData.erase(it) : std::next(it);
}

// Names and tags are for tools below the layer, which never see the layer's
// handles: accepted and dropped.
VKAPI_ATTR VkResult VKAPI_CALL
SetDebugUtilsObjectNameEXT(VkDevice device, const VkDebugUtilsObjectNameInfoEXT* info) {
  DeviceData& d = *deviceData(device);
  if (!isLayerHandle(d, info->objectType, info->objectHandle))
    return d.vk.SetDebugUtilsObjectNameEXT(device, info);
  return VK_SUCCESS;
}

VKAPI_ATTR VkResult VKAPI_CALL SetDebugUtilsObjectTagEXT(VkDevice device,
                                                         const VkDebugUtilsObjectTagInfoEXT* info) {
  DeviceData& d = *deviceData(device);
  if (!isLayerHandle(d, info->objectType, info->objectHandle))
    return d.vk.SetDebugUtilsObjectTagEXT(device, info);
  return VK_SUCCESS;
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

}  // namespace ommx::layer
