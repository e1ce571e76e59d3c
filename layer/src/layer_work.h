// The layer's own GPU work recorded into the application's command buffers
// (micromap builds, copies, queries; acceleration-structure records): its
// compute pipelines, how it dispatches them, the barriers around it, and
// putting back the application's state afterwards (layer_work.cpp).
#pragma once

#include "layer.h"

namespace ommx::layer {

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
// Workgroups of `perGroup` items for `items`, at most kMaxGroups.
uint32_t groupsFor(uint64_t items, uint32_t perGroup);
// Rebinds the application's compute pipeline and push constants the layer's
// dispatches disturbed (command_buffers.cpp tracks them).
void restoreState(DeviceData& d, VkCommandBuffer cb);
// The layer's pipelines, query pools, micromaps, acceleration-structure
// records and registry, with the device.
void destroyLayerObjects(DeviceData& d);

}  // namespace ommx::layer
