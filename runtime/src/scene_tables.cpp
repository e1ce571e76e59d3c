#include "ommx/scene_tables.h"

#include <cstring>
#include <map>
#include <string>

#include "ommx/table_layout.h"

namespace ommx {
namespace {

std::string at(uint32_t geometry) { return "geometries[" + std::to_string(geometry) + "]"; }

uint32_t indexCode(uint32_t indexType) {
  switch (indexType) {
    case kIndexTypeUint8: return OMMX_INDEX_CODE_UINT8;
    case kIndexTypeUint16: return OMMX_INDEX_CODE_UINT16;
    case kIndexTypeUint32: return OMMX_INDEX_CODE_UINT32;
    default: return OMMX_INDEX_CODE_NONE;
  }
}

constexpr uint32_t kExtensionInstanceFlags =
    kInstanceForceOpacityMicromap2State | kInstanceDisableOpacityMicromaps;

}  // namespace

Status EmulatedBlas::bind(Geometry& g, uint32_t index, const TrianglesOpacityMicromap& b) {
  const std::string where = at(index) + ".opacityMicromap";
  if (g.type != GeometryDesc::Type::kTriangles)
    return Status::error(where + ": a micromap can only be attached to triangle geometry");
  if (!isValidIndexType(b.indexType))
    return Status::error(where + ": indexType " + std::to_string(b.indexType) +
                         " is not UINT8, UINT16, UINT32 or NONE");
  const uint32_t size = indexTypeSize(b.indexType);
  if (size) {
    if (b.indexData == nullptr && g.primitiveCount)
      return Status::error(where + ": indexData is null");
    if (b.indexStride < size || b.indexStride % size)
      return Status::error(where + ": indexStride " + std::to_string(b.indexStride) +
                           " is not a non-zero multiple of the index size " + std::to_string(size));
  }
  const uint32_t available = b.micromap ? b.micromap->triangleCount() : 0;
  std::vector<uint8_t> packed(size_t(size) * g.primitiveCount);
  for (uint32_t t = 0; t < g.primitiveCount; ++t) {
    const uint32_t raw = readMicromapIndex(b.indexData, b.indexStride, b.indexType, t);
    if (size) std::memcpy(packed.data() + size_t(t) * size, &raw, size);  // little-endian host
    if (specialIndexState(raw, b.indexType)) continue;
    if (!b.micromap)
      return Status::error(where + ": micromap is null but the index of triangle " +
                           std::to_string(t) + " is " + std::to_string(raw) +
                           ", not a special index");
    const uint64_t used = uint64_t(raw) + b.baseTriangle;
    if (used >= available)
      return Status::error(where + ": the index of triangle " + std::to_string(t) + " is " +
                           std::to_string(raw) + " (+ baseTriangle " +
                           std::to_string(b.baseTriangle) + "), past the micromap's " +
                           std::to_string(available) + " triangles");
  }
  g.hasMicromap = true;
  g.indexType = b.indexType;
  g.indices = std::move(packed);
  g.baseTriangle = b.baseTriangle;
  g.micromap = b.micromap;
  return {};
}

Result<EmulatedBlas> EmulatedBlas::create(std::span<const GeometryDesc> geometries,
                                          VkBuildAccelerationStructureFlagsKHR buildFlags) {
  EmulatedBlas blas;
  blas.buildFlags_ = buildFlags;
  for (uint32_t i = 0; i < geometries.size(); ++i) {
    const GeometryDesc& d = geometries[i];
    Geometry g{d.type, d.primitiveCount, d.flags};
    if (d.opacityMicromap)
      if (Status s = bind(g, i, *d.opacityMicromap); !s) return s;
    blas.geometries_.push_back(std::move(g));
  }
  return blas;
}

bool EmulatedBlas::hasMicromaps() const {
  for (const Geometry& g : geometries_)
    if (g.hasMicromap) return true;
  return false;
}

VkGeometryFlagsKHR EmulatedBlas::driverGeometryFlags(uint32_t geometry) const {
  const Geometry& g = geometries_.at(geometry);
  return g.hasMicromap ? g.flags & ~VkGeometryFlagsKHR(VK_GEOMETRY_OPAQUE_BIT_KHR) : g.flags;
}

Status EmulatedBlas::updateOpacityMicromap(uint32_t geometry,
                                           const TrianglesOpacityMicromap& binding) {
  if (!(buildFlags_ & kBuildAllowOpacityMicromapUpdate))
    return Status::error(at(geometry) +
                         ": replacing a micromap needs a BLAS built with "
                         "ALLOW_OPACITY_MICROMAP_UPDATE");
  if (geometry >= geometries_.size())
    return Status::error(at(geometry) + ": the BLAS has only " +
                         std::to_string(geometries_.size()) + " geometries");
  Geometry updated = geometries_[geometry];
  if (Status s = bind(updated, geometry, binding); !s) return s;
  if (updated.hasMicromap != geometries_[geometry].hasMicromap)
    return Status::error(at(geometry) + ": an update cannot attach or detach a micromap");
  geometries_[geometry] = std::move(updated);
  return {};
}

Result<SceneTables> SceneTables::build(std::span<const VkAccelerationStructureInstanceKHR> instances,
                                       std::span<const EmulatedBlas* const> blases) {
  if (blases.size() != instances.size())
    return Status::error("SceneTables: " + std::to_string(instances.size()) + " instances but " +
                         std::to_string(blases.size()) + " BLAS descriptions");
  SceneTables t;
  std::vector<uint32_t>& w = t.words_;
  w.assign(OMMX_HEADER_WORDS + instances.size() * OMMX_INSTANCE_WORDS, 0);
  w[OMMX_HEADER_MAGIC] = OMMX_TABLE_MAGIC;
  w[OMMX_HEADER_VERSION] = OMMX_TABLE_VERSION;
  w[OMMX_HEADER_INSTANCE_COUNT] = uint32_t(instances.size());
  w[OMMX_HEADER_INSTANCES_OFFSET] = OMMX_HEADER_WORDS;

  // Geometry records, once per distinct BLAS; micromap records and data,
  // once per distinct micromap; index data per geometry.
  std::map<const EmulatedBlas*, uint32_t> blasRecords;
  std::map<const Micromap*, uint32_t> micromapRecords;
  struct Pending {
    uint32_t record;
    const EmulatedBlas::Geometry* geometry;
  };
  std::vector<Pending> pending;
  uint32_t geometryCount = 0;
  for (const EmulatedBlas* blas : blases) {
    if (!blas || !blas->hasMicromaps() || blasRecords.count(blas)) continue;
    blasRecords[blas] = uint32_t(w.size());
    for (const auto& g : blas->geometries()) {
      pending.push_back({uint32_t(w.size()), &g});
      w.resize(w.size() + OMMX_GEOMETRY_WORDS, 0);
      ++geometryCount;
    }
  }
  w[OMMX_HEADER_GEOMETRY_COUNT] = geometryCount;

  for (const Pending& p : pending) {
    const auto& g = *p.geometry;
    uint32_t flags = (g.flags & VK_GEOMETRY_OPAQUE_BIT_KHR) ? OMMX_GEOMETRY_OPAQUE : 0u;
    if (g.type == GeometryDesc::Type::kAabbs) flags |= OMMX_GEOMETRY_IS_AABBS;
    w[p.record + OMMX_GEOMETRY_PRIMITIVE_COUNT] = g.primitiveCount;
    if (!g.hasMicromap) {
      w[p.record + OMMX_GEOMETRY_FLAGS] = flags;
      continue;
    }
    flags |= OMMX_GEOMETRY_HAS_MICROMAP | indexCode(g.indexType) << OMMX_GEOMETRY_INDEX_SHIFT;
    w[p.record + OMMX_GEOMETRY_FLAGS] = flags;
    w[p.record + OMMX_GEOMETRY_BASE_TRIANGLE] = g.baseTriangle;
    if (!g.indices.empty()) {
      w[p.record + OMMX_GEOMETRY_INDEX_DATA] = uint32_t(w.size() * 4);
      const size_t start = w.size();
      w.resize(start + (g.indices.size() + 3) / 4, 0);
      std::memcpy(w.data() + start, g.indices.data(), g.indices.size());
    }
    if (g.micromap) {
      auto [it, added] = micromapRecords.emplace(g.micromap, 0u);
      if (added) {
        const Micromap& m = *g.micromap;
        it->second = uint32_t(w.size());
        const size_t records = w.size();
        w.resize(records + size_t(m.triangleCount()) * OMMX_TRIANGLE_WORDS, 0);
        const uint64_t dataStart = w.size() * 4;
        w.resize(w.size() + (m.data().size() + 3) / 4, 0);
        std::memcpy(w.data() + dataStart / 4, m.data().data(), m.data().size());
        for (uint32_t i = 0; i < m.triangleCount(); ++i) {
          const MicromapTriangleKHR& tri = m.triangles()[i];
          const uint64_t byteOffset = dataStart + tri.dataOffset;
          if (byteOffset > UINT32_MAX)
            return Status::error("SceneTables: the table exceeds 4 GiB");
          w[records + i * OMMX_TRIANGLE_WORDS + OMMX_TRIANGLE_DATA_BYTE_OFFSET] = uint32_t(byteOffset);
          w[records + i * OMMX_TRIANGLE_WORDS + OMMX_TRIANGLE_LEVEL_FORMAT] =
              uint32_t(tri.subdivisionLevel) | uint32_t(tri.format) << 16;
        }
      }
      w[p.record + OMMX_GEOMETRY_MICROMAP] = it->second;
    }
  }

  t.driverInstances_.assign(instances.begin(), instances.end());
  for (size_t i = 0; i < instances.size(); ++i) {
    const uint32_t flags = instances[i].flags;
    const EmulatedBlas* blas = blases[i];
    const bool lookup = blas && blasRecords.count(blas);
    if (lookup && (flags & kInstanceDisableOpacityMicromaps) &&
        !(blas->buildFlags() & kBuildAllowDisableOpacityMicromaps))
      return Status::error("instances[" + std::to_string(i) +
                           "]: DISABLE_OPACITY_MICROMAPS needs a BLAS built with "
                           "ALLOW_DISABLE_OPACITY_MICROMAPS");
    uint32_t* rec = &w[OMMX_HEADER_WORDS + i * OMMX_INSTANCE_WORDS];
    rec[OMMX_INSTANCE_FLAGS] = (flags & 0xFFu) | (lookup ? OMMX_INSTANCE_NEEDS_LOOKUP : 0u);
    if (lookup) {
      rec[OMMX_INSTANCE_GEOMETRIES] = blasRecords[blas];
      rec[OMMX_INSTANCE_GEOMETRY_COUNT] = blas->geometryCount();
    }
    // The driver must not commit candidates the micromap says to ignore.
    uint32_t driverFlags = flags & ~kExtensionInstanceFlags;
    if (lookup) driverFlags &= ~uint32_t(kInstanceForceOpaque);
    t.driverInstances_[i].flags = driverFlags & 0xFFu;
  }
  w[OMMX_HEADER_TOTAL_WORDS] = uint32_t(w.size());
  return t;
}

}  // namespace ommx
