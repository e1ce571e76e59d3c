// The layer's own GPU work (layer_work.h): its compute pipelines, created
// on first use from the embedded layer/shaders/*.comp, the barriers around
// its dispatches, and the application's state put back after them.
#include "layer_work.h"

#include <algorithm>
#include <iterator>

#include "shaders/kBuildDataSpv.h"
#include "shaders/kBuildRecordsSpv.h"
#include "shaders/kBuildScanSpv.h"
#include "shaders/kBuildSizesSpv.h"
#include "shaders/kCloneSpv.h"
#include "shaders/kDeserializeBodySpv.h"
#include "shaders/kDeserializeHeaderSpv.h"
#include "shaders/kIndexCopySpv.h"
#include "shaders/kInstancePrepSpv.h"
#include "shaders/kQueryCopySpv.h"
#include "shaders/kQueryWriteSpv.h"
#include "shaders/kSerializeSpv.h"

namespace ommx::layer {

// The layer does not know how the application synchronised its inputs
// against the layer's compute and transfer work, nor how it will consume
// the outputs; a full memory barrier on each side (and between passes)
// orders them all. HOST_READ: query results are read by vkGetQueryPoolResults.
void barrier(DeviceData& d, VkCommandBuffer cb, bool host) {
  VkMemoryBarrier b{VK_STRUCTURE_TYPE_MEMORY_BARRIER, nullptr, VK_ACCESS_MEMORY_WRITE_BIT,
                    VK_ACCESS_MEMORY_READ_BIT | VK_ACCESS_MEMORY_WRITE_BIT};
  VkPipelineStageFlags dst = VK_PIPELINE_STAGE_ALL_COMMANDS_BIT;
  if (host) {
    b.dstAccessMask |= VK_ACCESS_HOST_READ_BIT;
    dst |= VK_PIPELINE_STAGE_HOST_BIT;
  }
  d.vk.CmdPipelineBarrier(cb, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, dst, 0, 1, &b, 0, nullptr, 0,
                          nullptr);
}

uint32_t groupsFor(uint64_t items, uint32_t perGroup) {
  return uint32_t(std::min<uint64_t>((items + perGroup - 1) / perGroup, kMaxGroups));
}

VkPipeline DeviceData::pipeline(LayerPipeline which) {
  VkPipeline& p = pipelines[size_t(which)];
  if (p) return p;
  if (!pipelineLayout) {
    VkPushConstantRange range{VK_SHADER_STAGE_COMPUTE_BIT, 0, kPushBytes};
    VkPipelineLayoutCreateInfo li{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    li.pushConstantRangeCount = 1;
    li.pPushConstantRanges = &range;
    vk.CreatePipelineLayout(device, &li, nullptr, &pipelineLayout);
  }
  struct Code {
    const uint32_t* words;
    size_t bytes;
  };
  static const Code kCode[] = {
      {kBuildSizesSpv, sizeof(kBuildSizesSpv)},
      {kBuildScanSpv, sizeof(kBuildScanSpv)},
      {kBuildRecordsSpv, sizeof(kBuildRecordsSpv)},
      {kBuildDataSpv, sizeof(kBuildDataSpv)},
      {kCloneSpv, sizeof(kCloneSpv)},
      {kSerializeSpv, sizeof(kSerializeSpv)},
      {kDeserializeHeaderSpv, sizeof(kDeserializeHeaderSpv)},
      {kDeserializeBodySpv, sizeof(kDeserializeBodySpv)},
      {kQueryWriteSpv, sizeof(kQueryWriteSpv)},
      {kQueryCopySpv, sizeof(kQueryCopySpv)},
      {kIndexCopySpv, sizeof(kIndexCopySpv)},
      {kInstancePrepSpv, sizeof(kInstancePrepSpv)},
  };
  static_assert(std::size(kCode) == size_t(LayerPipeline::kCount));
  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = kCode[size_t(which)].bytes;
  mi.pCode = kCode[size_t(which)].words;
  VkShaderModule module = VK_NULL_HANDLE;
  vk.CreateShaderModule(device, &mi, nullptr, &module);
  VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
  ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  ci.stage.module = module;
  ci.stage.pName = "main";
  ci.layout = pipelineLayout;
  vk.CreateComputePipelines(device, VK_NULL_HANDLE, 1, &ci, nullptr, &p);
  vk.DestroyShaderModule(device, module, nullptr);
  return p;
}

void restoreState(DeviceData& d, VkCommandBuffer cb) {
  const CommandBufferState& s = d.commandBufferState(cb);
  if (s.computePipeline)
    d.vk.CmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, s.computePipeline);
  // The layer's push-constant layout disturbed the application's values.
  for (const auto& p : s.pushes)
    d.vk.CmdPushConstants(cb, p.layout, p.stages, p.offset, p.size, s.pushBytes.data() + p.offset);
}

void destroyLayerObjects(DeviceData& d) {
  for (VkPipeline p : d.pipelines)
    if (p) d.vk.DestroyPipeline(d.device, p, nullptr);
  if (d.pipelineLayout) d.vk.DestroyPipelineLayout(d.device, d.pipelineLayout, nullptr);
  for (auto& [h, q] : d.queryPools) destroyLayerBuffer(d, q->storage);
  d.queryPools.clear();
  d.micromaps.clear();
  d.accelerationStructures.clear();  // their records' buffers, slots and entries
  destroyRegistry(d);
}

}  // namespace ommx::layer
