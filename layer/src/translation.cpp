// Translation of the extension's enumerants wherever they appear in core
// calls: buffer usage (VkBufferCreateInfo::usage and a chained
// VkBufferUsageFlags2CreateInfoKHR), sync2 stages and accesses (barriers,
// events, timestamps, submits) and render pass 2 subpass dependencies. The
// buffers given a device address are remembered here too, so that builds
// can bound what they read at an address.
#include <algorithm>
#include <memory>

#include "chain_edit.h"
#include "layer.h"
#include "ommx/core/vk_maintenance5.h"

namespace ommx::layer {
namespace {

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

}  // namespace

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

namespace {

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

}  // namespace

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
