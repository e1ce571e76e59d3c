// Command-buffer state tracking: what the layer's dispatches disturb in a
// command buffer (the bound compute pipeline, the push constants), so that
// restoreState (layer_work.cpp) can put it back.
#include <cstring>
#include <iterator>

#include "layer.h"

namespace ommx::layer {

CommandBufferState& DeviceData::commandBufferState(VkCommandBuffer cb) {
  {
    std::shared_lock lock(commandBufferMutex);
    if (auto it = commandBuffers.find(cb); it != commandBuffers.end()) return *it->second;
  }
  std::unique_lock lock(commandBufferMutex);
  auto& s = commandBuffers[cb];
  if (!s) s = std::make_unique<CommandBufferState>();
  return *s;
}

VKAPI_ATTR VkResult VKAPI_CALL AllocateCommandBuffers(VkDevice device,
                                                      const VkCommandBufferAllocateInfo* info,
                                                      VkCommandBuffer* cbs) {
  DeviceData& d = *deviceData(device);
  VkResult r = d.vk.AllocateCommandBuffers(device, info, cbs);
  if (r != VK_SUCCESS) return r;
  std::unique_lock lock(d.commandBufferMutex);
  for (uint32_t i = 0; i < info->commandBufferCount; ++i)
    d.commandBuffers[cbs[i]] =
        std::make_unique<CommandBufferState>(CommandBufferState{info->commandPool});
  return r;
}

VKAPI_ATTR void VKAPI_CALL FreeCommandBuffers(VkDevice device, VkCommandPool pool, uint32_t count,
                                              const VkCommandBuffer* cbs) {
  DeviceData& d = *deviceData(device);
  {
    std::unique_lock lock(d.commandBufferMutex);
    for (uint32_t i = 0; i < count; ++i) d.commandBuffers.erase(cbs[i]);
  }
  d.vk.FreeCommandBuffers(device, pool, count, cbs);
}

VKAPI_ATTR void VKAPI_CALL DestroyCommandPool(VkDevice device, VkCommandPool pool,
                                              const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  {
    std::unique_lock lock(d.commandBufferMutex);
    for (auto it = d.commandBuffers.begin(); it != d.commandBuffers.end();)
      it = it->second->pool == pool ? d.commandBuffers.erase(it) : std::next(it);
  }
  d.vk.DestroyCommandPool(device, pool, allocator);
}

VKAPI_ATTR VkResult VKAPI_CALL BeginCommandBuffer(VkCommandBuffer cb,
                                                  const VkCommandBufferBeginInfo* info) {
  DeviceData& d = *deviceData(cb);
  CommandBufferState& s = d.commandBufferState(cb);
  s.computePipeline = VK_NULL_HANDLE;
  s.pushes.clear();
  s.pushBytes.clear();
  return d.vk.BeginCommandBuffer(cb, info);
}

VKAPI_ATTR void VKAPI_CALL CmdBindPipeline(VkCommandBuffer cb, VkPipelineBindPoint bindPoint,
                                           VkPipeline pipeline) {
  DeviceData& d = *deviceData(cb);
  if (bindPoint == VK_PIPELINE_BIND_POINT_COMPUTE)
    d.commandBufferState(cb).computePipeline = pipeline;
  d.vk.CmdBindPipeline(cb, bindPoint, pipeline);
}

VKAPI_ATTR void VKAPI_CALL CmdPushConstants(VkCommandBuffer cb, VkPipelineLayout layout,
                                            VkShaderStageFlags stages, uint32_t offset,
                                            uint32_t size, const void* values) {
  DeviceData& d = *deviceData(cb);
  CommandBufferState& s = d.commandBufferState(cb);
  if (s.pushBytes.size() < offset + size) s.pushBytes.resize(offset + size);
  std::memcpy(s.pushBytes.data() + offset, values, size);
  bool seen = false;
  for (const auto& p : s.pushes)
    seen |= p.layout == layout && p.stages == stages && p.offset == offset && p.size == size;
  if (!seen) s.pushes.push_back({layout, stages, offset, size});
  d.vk.CmdPushConstants(cb, layout, stages, offset, size, values);
}

}  // namespace ommx::layer
