// VK_EXT_opacity_micromap's commands: micromap objects, GPU builds, copies,
// serialization and the two micromap query types, all recorded as layer
// compute dispatches into the application's command buffer.
#include <algorithm>
#include <chrono>
#include <cstring>
#include <thread>

#include "buffer_update.h"
#include "layer.h"
#include "layer_work.h"
#include "ommx/core/micromap.h"
#include "ommx/layer_push_layout.h"
#include "ommx/micromap_layout.h"

namespace ommx::layer {
namespace {

// Push constants of layer/shaders/build.comp, copy.comp and query.comp.
OMMX_PUSH_STRUCT(BuildPush, OMMX_PUSH_BUILD);
OMMX_PUSH_STRUCT(ClonePush, OMMX_PUSH_CLONE);
OMMX_PUSH_STRUCT(SerializePush, OMMX_PUSH_SERIALIZE);
OMMX_PUSH_STRUCT(DeserializePush, OMMX_PUSH_DESERIALIZE);
OMMX_PUSH_STRUCT(QueryWritePush, OMMX_PUSH_QUERY_WRITE);
OMMX_PUSH_STRUCT(QueryCopyPush, OMMX_PUSH_QUERY_COPY);
static_assert(kPushBytes == OMMX_PUSH_MAX_BYTES);

uint64_t handleOf(const void* p) { return reinterpret_cast<uint64_t>(p); }

void versionWords(uint32_t out[8]) {
  uint8_t bytes[kMicromapVersionDataSize];
  emulationVersionData(bytes);
  std::memcpy(out, bytes, sizeof(bytes));
}

PhysicalDeviceOpacityMicromapPropertiesKHR limitsOf(const DeviceData& d) {
  PhysicalDeviceOpacityMicromapPropertiesKHR p = emulatedMicromapProperties();
  p.maxOpacity2StateSubdivisionLevel = d.maxLevel;
  p.maxOpacity4StateSubdivisionLevel = d.maxLevel;
  p.maxOpacityLossy4StateSubdivisionLevel = d.maxLevel;
  return p;
}

std::vector<MicromapUsageKHR> usageOf(const VkMicromapBuildInfoEXT& info) {
  std::vector<MicromapUsageKHR> usage(info.usageCountsCount);
  for (uint32_t i = 0; i < info.usageCountsCount; ++i) {
    const VkMicromapUsageEXT& u = info.pUsageCounts ? info.pUsageCounts[i] : *info.ppUsageCounts[i];
    usage[i] = {u.count, u.subdivisionLevel, u.format};
  }
  return usage;
}

struct BuildPlan {
  MicromapImageLayout image;  // offsets, sizes
  uint32_t blocks = 0;
  uint64_t scratchSize = 0;
};

// What a build of this histogram writes, or the reason it is refused.
Result<BuildPlan> planBuild(const DeviceData& d, const std::vector<MicromapUsageKHR>& usage) {
  auto size = micromapDeviceImageSize(usage, limitsOf(d));
  if (!size) return size.status();
  uint64_t triangles = 0, dataBytes = 0;
  for (const auto& u : usage) {
    triangles += u.count;
    dataBytes += uint64_t(u.count) * triangleDataSize(u.subdivisionLevel, u.format);
  }
  BuildPlan p;
  p.image = micromapImageLayout(usage.size(), triangles, dataBytes);
  p.blocks = uint32_t((triangles + 255) / 256);
  // Per triangle {start, size, source offset}, then one sum per block.
  p.scratchSize = std::max<uint64_t>(4, triangles * 12 + uint64_t(p.blocks) * 4);
  return p;
}

void writeWords(DeviceData& d, VkCommandBuffer cb, const Micromap& m, const uint32_t* words,
                size_t count) {
  updateBuffer(d, cb, m.buffer, m.offset, words, VkDeviceSize(count) * 4);
}

// An image with no triangles, flagged INVALID: what a refused build leaves.
void writeInvalidImage(DeviceData& d, VkCommandBuffer cb, const Micromap& m) {
  const auto h = micromapImageHeader(micromapImageLayout(0, 0, 0), true);
  writeWords(d, cb, m, h.data(), h.size());
}

}  // namespace

// ---------------------------------------------------------------- objects

VKAPI_ATTR VkResult VKAPI_CALL CreateMicromapEXT(VkDevice device,
                                                 const VkMicromapCreateInfoEXT* info,
                                                 const VkAllocationCallbacks*, VkMicromapEXT* out) {
  DeviceData& d = *deviceData(device);
  if (info->deviceAddress != 0 ||
      (info->createFlags & VK_MICROMAP_CREATE_DEVICE_ADDRESS_CAPTURE_REPLAY_BIT_EXT)) {
    reportFor(
        d, "vkCreateMicromapEXT: micromapCaptureReplay is not supported (deviceAddress must be 0)");
    return VK_ERROR_INVALID_OPAQUE_CAPTURE_ADDRESS_KHR;
  }
  auto m = std::make_unique<Micromap>();
  m->buffer = info->buffer;
  m->offset = info->offset;
  m->size = info->size;
  m->type = info->type;
  VkBufferDeviceAddressInfo a{VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO, nullptr, info->buffer};
  m->address = d.vk.GetBufferDeviceAddress(device, &a) + info->offset;
  std::lock_guard lock(d.mutex);
  *out = reinterpret_cast<VkMicromapEXT>(m.get());
  d.micromaps[handleOf(m.get())] = std::move(m);
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL DestroyMicromapEXT(VkDevice device, VkMicromapEXT micromap,
                                              const VkAllocationCallbacks*) {
  DeviceData& d = *deviceData(device);
  std::lock_guard lock(d.mutex);
  d.micromaps.erase(uint64_t(micromap));
  forgetLayerHandle(d, uint64_t(micromap));
}

VKAPI_ATTR void VKAPI_CALL GetMicromapBuildSizesEXT(VkDevice device,
                                                    VkAccelerationStructureBuildTypeKHR,
                                                    const VkMicromapBuildInfoEXT* info,
                                                    VkMicromapBuildSizesInfoEXT* sizes) {
  DeviceData& d = *deviceData(device);
  auto plan = planBuild(d, usageOf(*info));
  sizes->discardable = VK_FALSE;
  if (!plan) {
    // Undefined by the spec; the build of such a histogram writes only an
    // INVALID header, which these sizes hold.
    reportFor(d, "vkGetMicromapBuildSizesEXT: " + plan.message());
    sizes->micromapSize = OMMX_MM_HEADER_BYTES;
    sizes->buildScratchSize = 4;
    return;
  }
  sizes->micromapSize = plan->image.size;
  sizes->buildScratchSize = plan->scratchSize;
}

VKAPI_ATTR void VKAPI_CALL GetDeviceMicromapCompatibilityEXT(
    VkDevice, const VkMicromapVersionInfoEXT* info, VkAccelerationStructureCompatibilityKHR* out) {
  *out = micromapCompatibility(info->pVersionData) == MicromapCompatibility::kCompatible
             ? VK_ACCELERATION_STRUCTURE_COMPATIBILITY_COMPATIBLE_KHR
             : VK_ACCELERATION_STRUCTURE_COMPATIBILITY_INCOMPATIBLE_KHR;
}

// --------------------------------------------------------------- commands

namespace {

void recordBuild(DeviceData& d, VkCommandBuffer cb, const VkMicromapBuildInfoEXT& info) {
  Micromap* m = d.micromap(info.dstMicromap);
  if (!m) return;
  auto plan = planBuild(d, usageOf(info));
  if (!plan || plan->image.size > m->size) {
    reportFor(d,
              "vkCmdBuildMicromapsEXT: " +
                  (plan ? "the micromap's " + std::to_string(m->size) + " bytes cannot hold the " +
                              std::to_string(plan->image.size) + " the histogram needs"
                        : plan.message()) +
                  "; the micromap is built empty and INVALID");
    if (m->size >= OMMX_MM_HEADER_BYTES) writeInvalidImage(d, cb, *m);
    return;
  }
  const std::vector<MicromapUsageKHR> usage = usageOf(info);
  const MicromapImageLayout& image = plan->image;
  // The header and the histogram, up to the records.
  std::vector<uint32_t> head(image.records / 4, 0);
  const auto header = micromapImageHeader(image);
  std::copy(header.begin(), header.end(), head.begin());
  std::memcpy(head.data() + OMMX_MM_HEADER_WORDS, usage.data(), usage.size() * OMMX_MM_USAGE_BYTES);

  BuildPush p{};
  p.triangles = info.triangleArray.deviceAddress;
  p.data = info.data.deviceAddress;
  p.image = m->address;
  p.scratch = info.scratchData.deviceAddress;
  // Inputs are read only inside the buffers they lie in; a misaligned
  // address or stride counts as no input at all.
  const bool aligned =
      p.triangles % 4 == 0 && info.triangleArrayStride % 4 == 0 && info.triangleArrayStride >= 8;
  p.trianglesAvail = aligned ? d.availableAt(p.triangles) : 0;
  p.dataAvail = d.availableAt(p.data);
  p.stride = info.triangleArrayStride;
  p.triangleCount = uint32_t(image.triangles);
  p.recordsStart = uint32_t(image.records);
  p.dataStart = uint32_t(image.data);
  p.dataBytes = uint32_t(image.dataBytes);
  p.imageSize = uint32_t(image.size);
  p.max2 = p.max4 = d.maxLevel;
  p.blockCount = plan->blocks;
  p.dataAligned = p.data % 4 == 0;
  if (p.triangleCount > 0 && (p.scratch % 4 || d.availableAt(p.scratch) < plan->scratchSize)) {
    reportFor(
        d,
        "vkCmdBuildMicromapsEXT: scratchData does not hold the " +
            std::to_string(plan->scratchSize) +
            " bytes vkGetMicromapBuildSizesEXT asked for; the micromap is built empty and INVALID");
    writeInvalidImage(d, cb, *m);
    return;
  }
  writeWords(d, cb, *m, head.data(), head.size());
  if (image.triangles == 0 && image.size == image.data) return;
  barrier(d, cb, false);
  if (p.triangleCount > 0) {
    dispatch(d, cb, LayerPipeline::kBuildSizes, p, p.blockCount);
    barrier(d, cb, false);
    dispatch(d, cb, LayerPipeline::kBuildScan, p, 1);
    barrier(d, cb, false);
    dispatch(d, cb, LayerPipeline::kBuildRecords, p, p.blockCount);
    barrier(d, cb, false);
  }
  dispatch(d, cb, LayerPipeline::kBuildData, p,
           groupsFor((image.size - image.data) / 4, 256 * 64));  // 64 words each
}

}  // namespace

VKAPI_ATTR void VKAPI_CALL CmdBuildMicromapsEXT(VkCommandBuffer cb, uint32_t count,
                                                const VkMicromapBuildInfoEXT* infos) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  barrier(d, cb, false);
  for (uint32_t i = 0; i < count; ++i) recordBuild(d, cb, infos[i]);
  barrier(d, cb, false);
  restoreState(d, cb);
}

namespace {

// One layer pipeline as a copy command of its own: after the application's
// earlier work, before its later work, the application's bindings restored.
template <class P>
void dispatchBetweenBarriers(DeviceData& d, VkCommandBuffer cb, LayerPipeline which, const P& push,
                             uint32_t groups) {
  barrier(d, cb, false);
  dispatch(d, cb, which, push, groups);
  barrier(d, cb, false);
  restoreState(d, cb);
}

}  // namespace

VKAPI_ATTR void VKAPI_CALL CmdCopyMicromapEXT(VkCommandBuffer cb,
                                              const VkCopyMicromapInfoEXT* info) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  Micromap* src = d.micromap(info->src);
  Micromap* dst = d.micromap(info->dst);
  if (!src || !dst) return;
  // CLONE and COMPACT are the same copy: the image is already dense and
  // its records are relative to its start.
  ClonePush p{src->address, dst->address, src->size, dst->size};
  dispatchBetweenBarriers(d, cb, LayerPipeline::kClone, p,
                          groupsFor(std::min(src->size, dst->size) / 4, 256));
}

VKAPI_ATTR void VKAPI_CALL CmdCopyMicromapToMemoryEXT(VkCommandBuffer cb,
                                                      const VkCopyMicromapToMemoryInfoEXT* info) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  Micromap* src = d.micromap(info->src);
  if (!src) return;
  SerializePush p{src->address, info->dst.deviceAddress, src->size, {}};
  versionWords(p.version);
  dispatchBetweenBarriers(d, cb, LayerPipeline::kSerialize, p,
                          groupsFor((std::min<uint64_t>(src->size, UINT32_MAX) + 24 + 3) / 4, 256));
}

VKAPI_ATTR void VKAPI_CALL CmdCopyMemoryToMicromapEXT(VkCommandBuffer cb,
                                                      const VkCopyMemoryToMicromapInfoEXT* info) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  Micromap* dst = d.micromap(info->dst);
  if (!dst) return;
  DeserializePush p{};
  p.src = info->src.deviceAddress;
  p.dst = dst->address;
  p.srcAvail = p.src % 4 ? 0 : d.availableAt(p.src);
  p.dstCapacity = dst->size;
  versionWords(p.version);
  p.max2 = p.max4 = d.maxLevel;
  p.maxTriangles = emulatedMicromapProperties().maxMicromapTriangles;
  barrier(d, cb, false);
  dispatch(d, cb, LayerPipeline::kDeserializeHeader, p, 1);
  barrier(d, cb, false);
  dispatch(d, cb, LayerPipeline::kDeserializeBody, p, groupsFor(dst->size / 4, 256));
  barrier(d, cb, false);
  restoreState(d, cb);
}

VKAPI_ATTR void VKAPI_CALL CmdWriteMicromapsPropertiesEXT(VkCommandBuffer cb, uint32_t count,
                                                          const VkMicromapEXT* micromaps,
                                                          VkQueryType type, VkQueryPool pool,
                                                          uint32_t first) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  QueryPool* q = d.queryPool(pool);
  if (!q) return;
  barrier(d, cb, false);
  for (uint32_t i = 0; i < count && first + i < q->count; ++i) {
    Micromap* m = d.micromap(micromaps[i]);
    if (!m) continue;
    QueryWritePush p{m->address, q->storage.address + (first + i) * kQuerySlotBytes, m->size,
                     type == VK_QUERY_TYPE_MICROMAP_SERIALIZATION_SIZE_EXT ? 1u : 0u, 0};
    dispatch(d, cb, LayerPipeline::kQueryWrite, p, 1);
  }
  barrier(d, cb, true);
  restoreState(d, cb);
}

namespace {

// Host commands: micromapHostCommands is VK_FALSE; calling them is invalid
// usage, answered with an error rather than a crash.
VkResult hostCommand(VkDevice device, const char* name) {
  reportFor(*deviceData(device),
            std::string(name) + ": micromapHostCommands is not supported by the ommx layer");
  return VK_ERROR_FEATURE_NOT_PRESENT;
}

}  // namespace

VKAPI_ATTR VkResult VKAPI_CALL BuildMicromapsEXT(VkDevice device, VkDeferredOperationKHR, uint32_t,
                                                 const VkMicromapBuildInfoEXT*) {
  return hostCommand(device, "vkBuildMicromapsEXT");
}
VKAPI_ATTR VkResult VKAPI_CALL CopyMicromapEXT(VkDevice device, VkDeferredOperationKHR,
                                               const VkCopyMicromapInfoEXT*) {
  return hostCommand(device, "vkCopyMicromapEXT");
}
VKAPI_ATTR VkResult VKAPI_CALL CopyMicromapToMemoryEXT(VkDevice device, VkDeferredOperationKHR,
                                                       const VkCopyMicromapToMemoryInfoEXT*) {
  return hostCommand(device, "vkCopyMicromapToMemoryEXT");
}
VKAPI_ATTR VkResult VKAPI_CALL CopyMemoryToMicromapEXT(VkDevice device, VkDeferredOperationKHR,
                                                       const VkCopyMemoryToMicromapInfoEXT*) {
  return hostCommand(device, "vkCopyMemoryToMicromapEXT");
}
VKAPI_ATTR VkResult VKAPI_CALL WriteMicromapsPropertiesEXT(VkDevice device, uint32_t,
                                                           const VkMicromapEXT*, VkQueryType,
                                                           size_t, void*, size_t) {
  return hostCommand(device, "vkWriteMicromapsPropertiesEXT");
}

// ------------------------------------------------------------ query pools

namespace {

bool isMicromapQuery(VkQueryType t) {
  return t == VK_QUERY_TYPE_MICROMAP_SERIALIZATION_SIZE_EXT ||
         t == VK_QUERY_TYPE_MICROMAP_COMPACTED_SIZE_EXT;
}

}  // namespace

VKAPI_ATTR VkResult VKAPI_CALL CreateQueryPool(VkDevice device, const VkQueryPoolCreateInfo* info,
                                               const VkAllocationCallbacks* allocator,
                                               VkQueryPool* out) {
  DeviceData& d = *deviceData(device);
  if (!isMicromapQuery(info->queryType)) return d.vk.CreateQueryPool(device, info, allocator, out);
  auto q = std::make_unique<QueryPool>();
  q->type = info->queryType;
  q->count = info->queryCount;
  VkResult r = createLayerBuffer(d, std::max<VkDeviceSize>(1, info->queryCount) * kQuerySlotBytes,
                                 true, q->storage);
  if (r != VK_SUCCESS) return r;
  std::lock_guard lock(d.mutex);
  *out = reinterpret_cast<VkQueryPool>(q.get());
  d.queryPools[handleOf(q.get())] = std::move(q);
  return VK_SUCCESS;
}

namespace {

void destroyPool(DeviceData& d, QueryPool& q) { destroyLayerBuffer(d, q.storage); }

}  // namespace

VKAPI_ATTR void VKAPI_CALL DestroyQueryPool(VkDevice device, VkQueryPool pool,
                                            const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  std::unique_ptr<QueryPool> q;
  {
    std::lock_guard lock(d.mutex);
    auto it = d.queryPools.find(uint64_t(pool));
    if (it != d.queryPools.end()) {
      q = std::move(it->second);
      d.queryPools.erase(it);
      forgetLayerHandle(d, uint64_t(pool));
    }
  }
  if (q) return destroyPool(d, *q);
  d.vk.DestroyQueryPool(device, pool, allocator);
}

VKAPI_ATTR VkResult VKAPI_CALL GetQueryPoolResults(VkDevice device, VkQueryPool pool,
                                                   uint32_t first, uint32_t count, size_t dataSize,
                                                   void* data, VkDeviceSize stride,
                                                   VkQueryResultFlags flags) {
  DeviceData& d = *deviceData(device);
  QueryPool* q;
  {
    std::lock_guard lock(d.mutex);
    q = d.queryPool(pool);
  }
  if (!q)
    return d.vk.GetQueryPoolResults(device, pool, first, count, dataSize, data, stride, flags);
  if (first >= q->count) return VK_SUCCESS;
  count = std::min(count, q->count - first);  // past the pool: invalid usage, never read
  const bool is64 = flags & VK_QUERY_RESULT_64_BIT;
  const bool wait = flags & VK_QUERY_RESULT_WAIT_BIT;
  VkResult result = VK_SUCCESS;
  for (uint32_t i = 0; i < count; ++i) {
    const volatile uint8_t* slot = q->storage.mapped + (first + i) * kQuerySlotBytes;
    auto available = [&] { return *reinterpret_cast<const volatile uint32_t*>(slot + 8) != 0; };
    // A query that is never written would block forever; the spec allows
    // VK_ERROR_DEVICE_LOST after a finite time.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (wait && !available()) {
      if (std::chrono::steady_clock::now() > deadline) return VK_ERROR_DEVICE_LOST;
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    const bool avail = available();
    uint64_t value;
    std::memcpy(&value, const_cast<const uint8_t*>(slot), 8);
    if (!avail) {
      result = VK_NOT_READY;
      value = 0;  // PARTIAL: an intermediate value no larger than the result
    }
    uint8_t* out = static_cast<uint8_t*>(data) + i * stride;
    const bool writeValue = avail || (flags & VK_QUERY_RESULT_PARTIAL_BIT);
    if (is64) {
      if (writeValue) std::memcpy(out, &value, 8);
      if (flags & VK_QUERY_RESULT_WITH_AVAILABILITY_BIT) {
        const uint64_t a = avail;
        std::memcpy(out + 8, &a, 8);
      }
    } else {
      const uint32_t v = value > UINT32_MAX ? UINT32_MAX : uint32_t(value);
      if (writeValue) std::memcpy(out, &v, 4);
      if (flags & VK_QUERY_RESULT_WITH_AVAILABILITY_BIT) {
        const uint32_t a = avail;
        std::memcpy(out + 4, &a, 4);
      }
    }
  }
  return result;
}

VKAPI_ATTR void VKAPI_CALL CmdResetQueryPool(VkCommandBuffer cb, VkQueryPool pool, uint32_t first,
                                             uint32_t count) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  QueryPool* q = d.queryPool(pool);
  if (!q) return d.vk.CmdResetQueryPool(cb, pool, first, count);
  if (first >= q->count) return;
  count = std::min(count, q->count - first);
  if (count == 0) return;
  barrier(d, cb, false);
  d.vk.CmdFillBuffer(cb, q->storage.buffer, first * kQuerySlotBytes, count * kQuerySlotBytes, 0);
  barrier(d, cb, true);
}

VKAPI_ATTR void VKAPI_CALL ResetQueryPool(VkDevice device, VkQueryPool pool, uint32_t first,
                                          uint32_t count) {
  DeviceData& d = *deviceData(device);
  QueryPool* q;
  {
    std::lock_guard lock(d.mutex);
    q = d.queryPool(pool);
  }
  if (!q) return d.vk.ResetQueryPool(device, pool, first, count);
  if (first >= q->count) return;
  count = std::min(count, q->count - first);
  std::memset(q->storage.mapped + first * kQuerySlotBytes, 0, count * kQuerySlotBytes);
}

VKAPI_ATTR void VKAPI_CALL CmdCopyQueryPoolResults(VkCommandBuffer cb, VkQueryPool pool,
                                                   uint32_t first, uint32_t count, VkBuffer dst,
                                                   VkDeviceSize offset, VkDeviceSize stride,
                                                   VkQueryResultFlags flags) {
  DeviceData& d = *deviceData(cb);
  std::lock_guard lock(d.mutex);
  QueryPool* q = d.queryPool(pool);
  if (!q) return d.vk.CmdCopyQueryPoolResults(cb, pool, first, count, dst, offset, stride, flags);
  if (first >= q->count) return;
  count = std::min(count, q->count - first);
  // TRANSFER_DST buffers get a device address at creation for this copy.
  VkBufferDeviceAddressInfo ai{VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO, nullptr, dst};
  QueryCopyPush p{q->storage.address,
                  d.vk.GetBufferDeviceAddress(d.device, &ai) + offset,
                  stride,
                  first,
                  count,
                  flags,
                  0};
  barrier(d, cb, false);
  dispatch(d, cb, LayerPipeline::kQueryCopy, p, groupsFor(count, 64));
  barrier(d, cb, false);
  restoreState(d, cb);
}

Micromap* DeviceData::micromap(VkMicromapEXT handle) {
  auto it = micromaps.find(uint64_t(handle));
  return it == micromaps.end() ? nullptr : it->second.get();
}

QueryPool* DeviceData::queryPool(VkQueryPool handle) {
  auto it = queryPools.find(uint64_t(handle));
  return it == queryPools.end() ? nullptr : it->second.get();
}

}  // namespace ommx::layer
