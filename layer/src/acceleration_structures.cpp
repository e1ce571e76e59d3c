// Acceleration structures under the extension: what builds and copies
// leave in the registry (glsl/ommx/registry_layout.h) for lowered shaders,
// and what the driver gets instead of what the application passed.
//
//   create   BLAS: a registry entry keyed by its device address.
//            TLAS: a slot.
//   BLAS build  VkAccelerationStructureTrianglesOpacityMicromapEXT leaves
//            the chain and micromap geometry is built non-opaque (so every
//            candidate reaches the lookup); geometry records and a copy of
//            the micromap indices are written into a layer buffer and the
//            entry pointed at them, on the GPU timeline.
//   TLAS build  a prep dispatch rewrites the instances into a layer buffer
//            (custom index = slot, extension flags removed) and writes the
//            instance records and the slot; the driver builds from that.
//   copy     the copy shares the source's records: a BLAS copy's entry gets
//            the source's, a TLAS copy names the source's slot (its driver
//            instances do).
#include <algorithm>
#include <cstring>

#include "buffer_update.h"
#include "chain_edit.h"
#include "layer.h"
#include "layer_work.h"
#include "ommx/core/micromap_state.h"
#include "ommx/layer_push_layout.h"
#include "ommx/registry_layout.h"
#include "ommx/table_layout.h"

namespace ommx::layer {
namespace {

constexpr VkBuildAccelerationStructureFlagsKHR kExtensionBuildFlags =
    VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_OPACITY_MICROMAP_UPDATE_EXT |
    VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT |
    VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_OPACITY_MICROMAP_DATA_UPDATE_EXT;

// Push constants of layer/shaders/acceleration.comp.
OMMX_PUSH_STRUCT(IndexCopyPush, OMMX_PUSH_INDEX_COPY);
OMMX_PUSH_STRUCT(InstancePrepPush, OMMX_PUSH_INSTANCE_PREP);
// The prep shader moves the registry header, slots and instance records as
// uvec4s: the positions it assumes.
static_assert(OMMX_REG_W_BLAS_CAPACITY == 3 && OMMX_REG_W_SLOTS_OFFSET == 4 &&
              OMMX_REG_W_BLAS_OFFSET == 5 && OMMX_REG_W_MAX_PROBE == 6);
static_assert(OMMX_REG_S_INSTANCES == 0 && OMMX_REG_S_INSTANCE_COUNT == 8);
static_assert(OMMX_REG_INSTANCE_BYTES == 16 && OMMX_REG_I_CUSTOM_INDEX_FLAGS == 0 &&
              OMMX_REG_I_LAYER_FLAGS == 4 && OMMX_REG_I_BLAS == 8 && OMMX_REG_B_KEY == 0);

AccelerationStructure* find(DeviceData& d, VkAccelerationStructureKHR handle) {
  auto it = d.accelerationStructures.find(handle);
  return it == d.accelerationStructures.end() ? nullptr : &it->second;
}

bool isTopLevel(const VkAccelerationStructureBuildGeometryInfoKHR& info) {
  if (info.type == VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR) return true;
  if (info.type != VK_ACCELERATION_STRUCTURE_TYPE_GENERIC_KHR || info.geometryCount == 0)
    return false;
  const auto& g = info.pGeometries ? info.pGeometries[0] : *info.ppGeometries[0];
  return g.geometryType == VK_GEOMETRY_TYPE_INSTANCES_KHR;
}

// A buffer of at least `bytes` for this build's records: the current one
// unless it is too small or shared with a copy (which must keep reading
// what the source had when it was copied).
LayerBuffer* recordsBuffer(DeviceData& d, std::shared_ptr<BlasRecords>& records,
                           VkDeviceSize bytes) {
  if (!records || records.use_count() > 1) {
    records = std::make_shared<BlasRecords>();
    records->device = &d;
  }
  if (records->buffer.size < bytes) {
    const VkDeviceSize size = std::max<VkDeviceSize>(bytes, 2 * records->buffer.size);
    if (records->buffer.buffer) records->retired.push_back(records->buffer);
    records->buffer = {};
    if (createLayerBuffer(d, size, false, records->buffer) != VK_SUCCESS) return nullptr;
  }
  return &records->buffer;
}

// Per build: the driver's copies of what the application passed.
struct DriverBuild {
  VkAccelerationStructureBuildGeometryInfoKHR info;
  std::vector<VkAccelerationStructureGeometryKHR> geometries;
  std::vector<VkAccelerationStructureBuildRangeInfoKHR> ranges;
};

// ------------------------------------------------------------------ BLAS

// The driver's view of triangle geometry `g` (the layer's copy): its chain
// without the micromap structure, which the driver does not know. The chain
// is copied, never changed (chain_edit.h); `edits` keeps the copies alive
// for the driver's call.
void stripMicromap(VkAccelerationStructureGeometryKHR& g,
                   std::vector<std::unique_ptr<ChainEdit>>& edits) {
  edits.push_back(std::make_unique<ChainEdit>(
      g.geometry.triangles.pNext,
      std::initializer_list<VkStructureType>{
          VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT}));
  edits.back()->remove(VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT);
  g.geometry.triangles.pNext = edits.back()->head();
}

// Records a BLAS build's geometry records and index copies, and takes the
// micromap structures out of the driver's geometry.
void recordBlas(DeviceData& d, VkCommandBuffer cb, AccelerationStructure* as, DriverBuild& b,
                std::vector<std::unique_ptr<ChainEdit>>& unlinks) {
  const uint32_t n = b.info.geometryCount;
  std::vector<uint32_t> rec(size_t(n) * OMMX_REG_GEOMETRY_BYTES / 4, 0);
  struct Copy {
    IndexCopyPush push;
    VkDeviceSize offset;  // in the records buffer
    uint32_t geometry;
  };
  std::vector<Copy> copies;
  VkDeviceSize bytes = VkDeviceSize(n) * OMMX_REG_GEOMETRY_BYTES;
  uint32_t blasFlags = 0;
  // AABB geometry gets records too: the intersection prologue of ray
  // tracing pipelines culls by the AABB's opacity, which the driver no
  // longer applies once the ray's CullNoOpaque is taken from it.
  bool aabbs = false;
  for (uint32_t j = 0; j < n; ++j) {
    VkAccelerationStructureGeometryKHR& g = b.geometries[j];
    uint32_t* r = &rec[size_t(j) * OMMX_REG_GEOMETRY_BYTES / 4];
    const bool opaque = g.flags & VK_GEOMETRY_OPAQUE_BIT_KHR;
    if (g.geometryType == VK_GEOMETRY_TYPE_AABBS_KHR) {
      aabbs = true;
      r[OMMX_REG_G_FLAGS / 4] = OMMX_GEOMETRY_IS_AABBS | (opaque ? OMMX_GEOMETRY_OPAQUE : 0u);
      continue;
    }
    if (g.geometryType != VK_GEOMETRY_TYPE_TRIANGLES_KHR) continue;
    const auto* omm = findInChain<VkAccelerationStructureTrianglesOpacityMicromapEXT>(
        g.geometry.triangles.pNext,
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT);
    r[OMMX_REG_G_FLAGS / 4] = opaque ? OMMX_GEOMETRY_OPAQUE : 0u;
    if (!omm) continue;
    stripMicromap(g, unlinks);
    // Every candidate must reach the lookup, which applies the opaque flag
    // itself where the micromap does not decide.
    g.flags &= ~VK_GEOMETRY_OPAQUE_BIT_KHR;
    blasFlags |= OMMX_REG_BLAS_HAS_MICROMAPS;
    const uint32_t code = indexTypeCode(omm->indexType);
    const uint32_t primitives = b.ranges[j].primitiveCount;
    const Micromap* m = omm->micromap ? d.micromap(omm->micromap) : nullptr;
    r[OMMX_REG_G_FLAGS / 4] |= OMMX_GEOMETRY_HAS_MICROMAP | (code << OMMX_GEOMETRY_INDEX_SHIFT);
    r[OMMX_REG_G_BASE_TRIANGLE / 4] = omm->baseTriangle;
    const uint64_t image = m ? m->address : 0;
    std::memcpy(&r[OMMX_REG_G_MICROMAP / 4], &image, 8);
    if (code == OMMX_INDEX_CODE_NONE) {
      r[OMMX_REG_G_PRIMITIVE_COUNT / 4] = primitives;
      continue;
    }
    // Indices are read only inside the application's buffer; primitives
    // past its end read as having no micromap (docs/layer.md).
    const uint32_t size = indexTypeSize(omm->indexType);
    const VkDeviceAddress src = omm->indexBuffer.deviceAddress;
    const VkDeviceSize avail = src ? d.availableAt(src) : 0;
    const VkDeviceSize stride = omm->indexStride;
    uint64_t inside = 0;
    if (avail >= size) inside = stride == 0 ? primitives : (avail - size) / stride + 1;
    const uint32_t count = uint32_t(std::min<uint64_t>(inside, primitives));
    if (count < primitives)
      reportFor(d, "vkCmdBuildAccelerationStructuresKHR: pGeometries[" + std::to_string(j) +
                       "]: the micromap index buffer holds " + std::to_string(count) + " of the " +
                       std::to_string(primitives) +
                       " indices the geometry needs; the rest of its triangles have no micromap");
    r[OMMX_REG_G_PRIMITIVE_COUNT / 4] = count;
    if (count == 0) continue;
    copies.push_back({{src, 0, stride, count, size}, bytes, j});
    bytes += (VkDeviceSize(count) * 4 + 7) & ~VkDeviceSize(7);
  }
  if (!as || as->entry == kNoEntry) return;

  uint64_t entry[2] = {0, 0};  // geometries address; count | flags << 32
  if (blasFlags || aabbs) {
    LayerBuffer* buf = recordsBuffer(d, as->blas, bytes);
    if (!buf) {
      reportFor(d,
                "vkCmdBuildAccelerationStructuresKHR: out of memory for the BLAS's micromap "
                "records; its micromaps are ignored");
    } else {
      for (Copy& c : copies) {
        c.push.dst = buf->address + c.offset;
        std::memcpy(&rec[size_t(c.geometry) * OMMX_REG_GEOMETRY_BYTES / 4 + OMMX_REG_G_INDICES / 4],
                    &c.push.dst, 8);
      }
      updateBuffer(d, cb, buf->buffer, 0, rec.data(), rec.size() * 4);
      for (const Copy& c : copies)
        dispatch(d, cb, LayerPipeline::kIndexCopy, c.push, groupsFor(c.push.count, 64 * 16));
      entry[0] = buf->address;
      entry[1] = uint64_t(n) | (uint64_t(blasFlags) << 32);
    }
  } else {
    as->blas.reset();  // nothing to keep; copies keep their own reference
  }
  const VkDeviceSize at = d.registry.blasEntryAddress(as->entry) - d.registry.buffer.address;
  updateBuffer(d, cb, d.registry.buffer.buffer, at + OMMX_REG_B_GEOMETRIES, entry, sizeof(entry));
}

// ------------------------------------------------------------------ TLAS

void recordTlas(DeviceData& d, VkCommandBuffer cb, AccelerationStructure* as, DriverBuild& b) {
  if (!as || b.info.geometryCount == 0) return;
  VkAccelerationStructureGeometryKHR& g = b.geometries[0];
  VkAccelerationStructureBuildRangeInfoKHR& range = b.ranges[0];
  const uint32_t n = range.primitiveCount;
  // A copy names this TLAS's slot in its driver instances: a rebuild gets
  // a slot of its own so the copy keeps its records.
  if (!as->tlas || as->tlas.use_count() > 1) {
    auto fresh = std::make_shared<TlasRecords>();
    fresh->device = &d;
    fresh->slot = allocateSlot(d);
    as->tlas = fresh;
  }
  TlasRecords& t = *as->tlas;
  if (t.slot == 0) {
    reportFor(
        d,
        "vkCmdBuildAccelerationStructuresKHR: every one of the layer's " +
            std::to_string(d.registry.slotCapacity - 1) +
            " TLAS slots is taken (OMMX_LAYER_MAX_TLAS); this TLAS's instances see no micromaps");
    return;
  }
  if (t.capacity < n || !t.buffer.buffer) {
    if (t.buffer.buffer) t.retired.push_back(t.buffer);
    t.buffer = {};
    t.capacity = std::max<uint32_t>(std::max<uint32_t>(n, 1), 2 * t.capacity);
    const VkDeviceSize bytes = VkDeviceSize(t.capacity) * (64 + OMMX_REG_INSTANCE_BYTES);
    if (createLayerBuffer(d, bytes, false, t.buffer) != VK_SUCCESS) {
      t.capacity = 0;
      reportFor(d,
                "vkCmdBuildAccelerationStructuresKHR: out of memory for the TLAS's instance "
                "records; its instances see no micromaps");
      return;
    }
  }
  const VkAccelerationStructureGeometryInstancesDataKHR& inst = g.geometry.instances;
  InstancePrepPush p{};
  p.src = inst.data.deviceAddress + range.primitiveOffset;
  p.driverInstances = t.buffer.address;
  p.records = t.buffer.address + VkDeviceSize(t.capacity) * 64;
  p.registry = d.registry.buffer.address;
  p.count = n;
  p.arrayOfPointers = inst.arrayOfPointers;
  p.slot = t.slot;
  p.available =
      inst.arrayOfPointers ? n : uint32_t(std::min<uint64_t>(n, d.availableAt(p.src) / 64));
  if (!inst.arrayOfPointers && p.available < n)
    reportFor(d, "vkCmdBuildAccelerationStructuresKHR: the instance buffer holds " +
                     std::to_string(p.available) + " of the " + std::to_string(n) +
                     " instances the build reads; the rest are built inactive");
  dispatch(d, cb, LayerPipeline::kInstancePrep, p, groupsFor(n, 64 * 16));
  g.geometry.instances.arrayOfPointers = VK_FALSE;
  g.geometry.instances.data.deviceAddress = t.buffer.address;
  range.primitiveOffset = 0;
}

}  // namespace

// ------------------------------------------------------------ entry points

VKAPI_ATTR VkResult VKAPI_CALL CreateAccelerationStructureKHR(
    VkDevice device, const VkAccelerationStructureCreateInfoKHR* info,
    const VkAllocationCallbacks* allocator, VkAccelerationStructureKHR* out) {
  DeviceData& d = *deviceData(device);
  VkResult r = d.vk.CreateAccelerationStructureKHR(device, info, allocator, out);
  if (r != VK_SUCCESS) return r;
  VkAccelerationStructureDeviceAddressInfoKHR ai{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_DEVICE_ADDRESS_INFO_KHR, nullptr, *out};
  AccelerationStructure as;
  as.type = info->type;
  as.address = d.vk.GetAccelerationStructureDeviceAddressKHR(device, &ai);
  std::lock_guard lock(d.mutex);
  if (info->type != VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR) {
    as.entry = insertBlasEntry(d, as.address);
    if (as.entry == kNoEntry) {
      reportFor(
          d, "vkCreateAccelerationStructureKHR: the layer's BLAS registry is full (" +
                 std::to_string(d.registry.blasCapacity) +
                 " entries, OMMX_LAYER_MAX_BLAS); raise it to create more acceleration structures");
      d.vk.DestroyAccelerationStructureKHR(device, *out, allocator);
      *out = VK_NULL_HANDLE;
      return VK_ERROR_OUT_OF_DEVICE_MEMORY;
    }
  }
  d.accelerationStructures[*out] = std::move(as);
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL DestroyAccelerationStructureKHR(VkDevice device,
                                                           VkAccelerationStructureKHR handle,
                                                           const VkAllocationCallbacks* allocator) {
  DeviceData& d = *deviceData(device);
  {
    std::lock_guard lock(d.mutex);
    if (AccelerationStructure* as = find(d, handle)) {
      if (as->entry != kNoEntry) eraseBlasEntry(d, as->entry);
      d.accelerationStructures.erase(handle);
    }
  }
  d.vk.DestroyAccelerationStructureKHR(device, handle, allocator);
}

namespace {

// The driver's copies: geometry arrays flattened, build flags and micromap
// structures it does not know taken out (recordBlas).
DriverBuild driverCopy(const VkAccelerationStructureBuildGeometryInfoKHR& info,
                       const VkAccelerationStructureBuildRangeInfoKHR* ranges) {
  DriverBuild b{info, {}, {}};
  b.info.flags &= ~kExtensionBuildFlags;
  for (uint32_t j = 0; j < info.geometryCount; ++j)
    b.geometries.push_back(info.pGeometries ? info.pGeometries[j] : *info.ppGeometries[j]);
  b.info.pGeometries = b.geometries.data();
  b.info.ppGeometries = nullptr;
  if (ranges) b.ranges.assign(ranges, ranges + info.geometryCount);
  return b;
}

}  // namespace

VKAPI_ATTR void VKAPI_CALL GetAccelerationStructureBuildSizesKHR(
    VkDevice device, VkAccelerationStructureBuildTypeKHR type,
    const VkAccelerationStructureBuildGeometryInfoKHR* info, const uint32_t* maxPrimitiveCounts,
    VkAccelerationStructureBuildSizesInfoKHR* sizes) {
  DeviceData& d = *deviceData(device);
  DriverBuild b = driverCopy(*info, nullptr);
  std::vector<std::unique_ptr<ChainEdit>> unlinks;
  for (auto& g : b.geometries)
    if (g.geometryType == VK_GEOMETRY_TYPE_TRIANGLES_KHR) stripMicromap(g, unlinks);
  d.vk.GetAccelerationStructureBuildSizesKHR(device, type, &b.info, maxPrimitiveCounts, sizes);
}

VKAPI_ATTR void VKAPI_CALL CmdBuildAccelerationStructuresKHR(
    VkCommandBuffer cb, uint32_t count, const VkAccelerationStructureBuildGeometryInfoKHR* infos,
    const VkAccelerationStructureBuildRangeInfoKHR* const* ranges) {
  DeviceData& d = *deviceData(cb);
  std::vector<DriverBuild> builds;
  builds.reserve(count);
  std::vector<std::unique_ptr<ChainEdit>> unlinks;
  {
    std::lock_guard lock(d.mutex);
    // Inputs (indices, instances) may have been written by earlier commands.
    barrier(d, cb, false);
    for (uint32_t i = 0; i < count; ++i) {
      builds.push_back(driverCopy(infos[i], ranges[i]));
      AccelerationStructure* as = find(d, infos[i].dstAccelerationStructure);
      if (isTopLevel(infos[i]))
        recordTlas(d, cb, as, builds.back());
      else
        recordBlas(d, cb, as, builds.back(), unlinks);
    }
    barrier(d, cb, false);
    restoreState(d, cb);
  }
  std::vector<VkAccelerationStructureBuildGeometryInfoKHR> driverInfos;
  std::vector<const VkAccelerationStructureBuildRangeInfoKHR*> driverRanges;
  for (DriverBuild& b : builds) {
    b.info.pGeometries = b.geometries.data();
    driverInfos.push_back(b.info);
    driverRanges.push_back(b.ranges.data());
  }
  d.vk.CmdBuildAccelerationStructuresKHR(cb, count, driverInfos.data(), driverRanges.data());
}

VKAPI_ATTR void VKAPI_CALL CmdCopyAccelerationStructureKHR(
    VkCommandBuffer cb, const VkCopyAccelerationStructureInfoKHR* info) {
  DeviceData& d = *deviceData(cb);
  {
    std::lock_guard lock(d.mutex);
    AccelerationStructure* src = find(d, info->src);
    AccelerationStructure* dst = find(d, info->dst);
    if (src && dst) {
      dst->tlas = src->tlas;
      dst->blas = src->blas;
      if (src->entry != kNoEntry && dst->entry != kNoEntry) {
        // The copy's entry reads the source's records, as they are when the
        // copy executes.
        const VkDeviceSize base = d.registry.buffer.address;
        VkBufferCopy region{d.registry.blasEntryAddress(src->entry) - base + OMMX_REG_B_GEOMETRIES,
                            d.registry.blasEntryAddress(dst->entry) - base + OMMX_REG_B_GEOMETRIES,
                            OMMX_REG_BLAS_BYTES - OMMX_REG_B_GEOMETRIES};
        barrier(d, cb, false);
        d.vk.CmdCopyBuffer(cb, d.registry.buffer.buffer, d.registry.buffer.buffer, 1, &region);
        barrier(d, cb, false);
      }
    }
  }
  d.vk.CmdCopyAccelerationStructureKHR(cb, info);
}

// Serialized acceleration structures carry no layer records: a
// deserialized one sees no micromaps. Said once per device.
VKAPI_ATTR void VKAPI_CALL CmdCopyMemoryToAccelerationStructureKHR(
    VkCommandBuffer cb, const VkCopyMemoryToAccelerationStructureInfoKHR* info) {
  DeviceData& d = *deviceData(cb);
  if (!d.warnedDeserializedAccelerationStructure.exchange(true))
    reportFor(d,
              "vkCmdCopyMemoryToAccelerationStructureKHR: the ommx layer keeps no micromap "
              "records in serialized acceleration structures; a deserialized one traverses "
              "without micromaps",
              VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT);
  d.vk.CmdCopyMemoryToAccelerationStructureKHR(cb, info);
}

// Host and indirect builds cannot run the layer's prep (they are hidden
// from the features the layer reports).
VKAPI_ATTR VkResult VKAPI_CALL
BuildAccelerationStructuresKHR(VkDevice device, VkDeferredOperationKHR, uint32_t,
                               const VkAccelerationStructureBuildGeometryInfoKHR*,
                               const VkAccelerationStructureBuildRangeInfoKHR* const*) {
  reportFor(*deviceData(device),
            "vkBuildAccelerationStructuresKHR: host builds are not available with the ommx layer "
            "(accelerationStructureHostCommands is reported false)");
  return VK_ERROR_FEATURE_NOT_PRESENT;
}

VKAPI_ATTR void VKAPI_CALL CmdBuildAccelerationStructuresIndirectKHR(
    VkCommandBuffer cb, uint32_t, const VkAccelerationStructureBuildGeometryInfoKHR*,
    const VkDeviceAddress*, const uint32_t*, const uint32_t* const*) {
  reportFor(*deviceData(cb),
            "vkCmdBuildAccelerationStructuresIndirectKHR: indirect builds are not available with "
            "the ommx layer (accelerationStructureIndirectBuild is reported false); nothing was "
            "recorded");
}

TlasRecords::~TlasRecords() {
  if (!device) return;
  freeSlot(*device, slot);
  destroyLayerBuffer(*device, buffer);
  for (LayerBuffer& b : retired) destroyLayerBuffer(*device, b);
}

BlasRecords::~BlasRecords() {
  if (!device) return;
  destroyLayerBuffer(*device, buffer);
  for (LayerBuffer& b : retired) destroyLayerBuffer(*device, b);
}

}  // namespace ommx::layer
