#include "ommx/runtime/scene_tables.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <string>

#include "ommx/core/bird_curve.h"
#include "ommx/table_layout.h"

namespace ommx {
namespace {

std::string at(uint32_t geometry) { return "geometries[" + std::to_string(geometry) + "]"; }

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
                                          VkBuildAccelerationStructureFlagsKHR buildFlags,
                                          const EmulatedBlasOptions& options) {
  EmulatedBlas blas;
  blas.buildFlags_ = buildFlags;
  blas.partition_ = options.partitionOpaqueTriangles;
  if (options.partitionRun == 0)
    return Status::error("EmulatedBlasOptions::partitionRun must be at least 1");
  blas.partitionRun_ = options.partitionRun;
  for (uint32_t i = 0; i < geometries.size(); ++i) {
    const GeometryDesc& d = geometries[i];
    Geometry g{d.type, d.primitiveCount, d.flags};
    if (d.opacityMicromap)
      if (Status s = bind(g, i, *d.opacityMicromap); !s) return s;
    blas.geometries_.push_back(std::move(g));
  }
  if (Status s = blas.makeDriverGeometries(geometries); !s) return s;
  return blas;
}

namespace {

// Whether primitive p of g is opaque by its micromap alone: a FULLY_OPAQUE
// special index, or a micromap triangle whose every micro-triangle is
// opaque. Such a triangle is opaque for every ray and instance flag that
// leaves micromaps on.
bool isOpaqueByMicromap(const EmulatedBlas::Geometry& g, uint32_t p) {
  uint32_t raw = p;
  if (const uint32_t size = indexTypeSize(g.indexType)) {
    raw = 0;
    std::memcpy(&raw, g.indices.data() + size_t(p) * size, size);
  }
  if (auto state = specialIndexState(raw, g.indexType)) return *state == MicromapState::kOpaque;
  return g.micromap->isEntirelyOpaque(raw + g.baseTriangle);
}

}  // namespace

Status EmulatedBlas::makeDriverGeometries(std::span<const GeometryDesc> descs) {
  driver_.clear();
  partitioned_ = opaqueByMicromap_ = false;
  for (uint32_t gi = 0; gi < geometries_.size(); ++gi) {
    const Geometry& g = geometries_[gi];
    DriverGeometry plain;
    plain.appGeometry = gi;
    plain.flags = driverGeometryFlags(gi);
    std::vector<bool> isOpaque;
    bool anyOpaque = false, allOpaque = true;
    if (partition_ && g.hasMicromap)
      for (uint32_t p = 0; p < g.primitiveCount; ++p) {
        isOpaque.push_back(isOpaqueByMicromap(g, p));
        anyOpaque |= isOpaque.back();
        allOpaque &= isOpaque.back();
      }
    if (!anyOpaque) {
      driver_.push_back(std::move(plain));
      continue;
    }
    opaqueByMicromap_ = true;
    if (allOpaque) {  // every triangle: the whole geometry is built opaque
      plain.flags |= VK_GEOMETRY_OPAQUE_BIT_KHR;
      driver_.push_back(std::move(plain));
      continue;
    }
    const std::span<const uint32_t> vi = descs[gi].vertexIndices;
    if (!vi.empty() && vi.size() < size_t(g.primitiveCount) * 3)
      return Status::error(at(gi) + ".vertexIndices: " + std::to_string(vi.size()) +
                           " indices for " + std::to_string(g.primitiveCount) +
                           " triangles (partitionOpaqueTriangles needs three per triangle, or "
                           "none for a geometry that is not indexed)");
    partitioned_ = true;
    // Run by run of the application's order: builders that split the
    // primitive list where it stands (lavapipe's) keep neighbours together.
    for (uint64_t start = 0; start < g.primitiveCount; start += partitionRun_) {
      const uint64_t end = std::min<uint64_t>(g.primitiveCount, start + partitionRun_);
      for (const bool opaquePart : {true, false}) {
        DriverGeometry d;
        d.kind = DriverGeometry::Kind::kPartition;
        d.appGeometry = gi;
        d.flags = opaquePart ? g.flags | VK_GEOMETRY_OPAQUE_BIT_KHR
                             : g.flags & ~VkGeometryFlagsKHR(VK_GEOMETRY_OPAQUE_BIT_KHR);
        for (uint32_t p = uint32_t(start); p < end; ++p) {
          if (isOpaque[p] != opaquePart) continue;
          d.appPrimitives.push_back(p);
          for (uint32_t k = 0; k < 3; ++k)
            d.vertexIndices.push_back(vi.empty() ? 3 * p + k : vi[size_t(p) * 3 + k]);
        }
        if (!d.appPrimitives.empty()) driver_.push_back(std::move(d));
      }
    }
  }
  return {};
}

Result<std::vector<float>> DriverGeometry::gatherVertices(std::span<const float> positions) const {
  std::vector<float> out;
  out.reserve(vertexIndices.size() * 3);
  for (uint32_t v : vertexIndices) {
    if (3 * size_t(v) + 3 > positions.size())
      return Status::error("partition of geometries[" + std::to_string(appGeometry) + "]: vertex " +
                           std::to_string(v) + " is past the " +
                           std::to_string(positions.size() / 3) + " positions");
    out.insert(out.end(), positions.begin() + 3 * size_t(v), positions.begin() + 3 * size_t(v) + 3);
  }
  return out;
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
  if (partition_)
    return Status::error(at(geometry) +
                         ": a BLAS built with partitionOpaqueTriangles is rebuilt, not updated, "
                         "when its micromap changes (the partition follows the micromap)");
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

Result<SceneTables> SceneTables::build(
    std::span<const VkAccelerationStructureInstanceKHR> instances,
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

  // Where some driver geometry is opaque only by its micromap, rays that
  // micromaps do not apply to get every candidate from the driver and read
  // each one's opacity from the records: every BLAS needs them then.
  bool opaqueByMicromap = false;
  for (const EmulatedBlas* blas : blases) opaqueByMicromap |= blas && blas->opaqueByMicromap();
  if (opaqueByMicromap)
    for (size_t i = 0; i < blases.size(); ++i)
      if (!blases[i])
        return Status::error("instances[" + std::to_string(i) +
                             "]: has no EmulatedBlas, but the scene has geometry that is opaque "
                             "by its micromap (partitionOpaqueTriangles), so every BLAS must be "
                             "described");
  w[OMMX_HEADER_FLAGS] = opaqueByMicromap ? OMMX_HEADER_OPAQUE_BY_MICROMAP : 0u;

  // Geometry records, once per distinct BLAS; micromap records and data,
  // once per distinct micromap; index data per geometry.
  std::map<const EmulatedBlas*, uint32_t> blasRecords;
  std::map<const Micromap*, uint32_t> micromapRecords;
  std::map<const EmulatedBlas::Geometry*, uint32_t> indexData;  // byte offsets
  struct Pending {
    uint32_t record;
    const EmulatedBlas::Geometry* geometry;
  };
  std::vector<Pending> pending;
  uint32_t geometryCount = 0;
  std::vector<std::pair<uint32_t, const DriverGeometry*>> partitions;
  for (const EmulatedBlas* blas : blases) {
    // AABB geometry gets records too: an intersection shader has no other way
    // to learn an AABB's opacity, which CullOpaque/CullNoOpaque (the latter
    // hidden from the driver) depend on (docs/ray-tracing.md). Its instances
    // still read only their flags word in ray queries (no NEEDS_LOOKUP).
    if (!blas) continue;
    bool aabbs = false;
    for (const EmulatedBlas::Geometry& g : blas->geometries())
      aabbs |= g.type == GeometryDesc::Type::kAabbs;
    if (blasRecords.count(blas) || (!blas->hasMicromaps() && !opaqueByMicromap && !aabbs)) continue;
    blasRecords[blas] = uint32_t(w.size());
    for (const DriverGeometry& d : blas->driverGeometries()) {
      const uint32_t record = uint32_t(w.size());
      w.resize(w.size() + OMMX_GEOMETRY_WORDS, 0);
      w[record + OMMX_GEOMETRY_APP_GEOMETRY] = d.appGeometry;
      // A partition's record is its application geometry's, plus the map.
      pending.push_back({record, &blas->geometries()[d.appGeometry]});
      if (d.kind == DriverGeometry::Kind::kPartition) partitions.push_back({record, &d});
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
    flags |= OMMX_GEOMETRY_HAS_MICROMAP | indexTypeCode(g.indexType) << OMMX_GEOMETRY_INDEX_SHIFT;
    w[p.record + OMMX_GEOMETRY_FLAGS] = flags;
    w[p.record + OMMX_GEOMETRY_BASE_TRIANGLE] = g.baseTriangle;
    if (!g.indices.empty()) {
      // Once per application geometry: its partitions share the copy.
      auto [it, added] = indexData.emplace(&g, 0u);
      if (added) {
        const uint64_t byteOffset = uint64_t(w.size()) * 4;
        if (byteOffset > UINT32_MAX) return Status::error("SceneTables: the table exceeds 4 GiB");
        it->second = uint32_t(byteOffset);
        const size_t start = w.size();
        w.resize(start + (g.indices.size() + 3) / 4, 0);
        std::memcpy(w.data() + start, g.indices.data(), g.indices.size());
      }
      w[p.record + OMMX_GEOMETRY_INDEX_DATA] = it->second;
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
          if (byteOffset > UINT32_MAX) return Status::error("SceneTables: the table exceeds 4 GiB");
          w[records + i * OMMX_TRIANGLE_WORDS + OMMX_TRIANGLE_DATA_BYTE_OFFSET] =
              uint32_t(byteOffset);
          w[records + i * OMMX_TRIANGLE_WORDS + OMMX_TRIANGLE_LEVEL_FORMAT] =
              uint32_t(tri.subdivisionLevel) | uint32_t(tri.format) << 16;
        }
      }
      w[p.record + OMMX_GEOMETRY_MICROMAP] = it->second;
    }
  }

  for (const auto& [record, d] : partitions) {
    w[record + OMMX_GEOMETRY_FLAGS] |= OMMX_GEOMETRY_IS_PARTITION;
    w[record + OMMX_GEOMETRY_PRIMITIVE_MAP] = uint32_t(w.size());
    w.push_back(uint32_t(d->appPrimitives.size()));
    w.insert(w.end(), d->appPrimitives.begin(), d->appPrimitives.end());
  }

  t.driverInstances_.assign(instances.begin(), instances.end());
  for (size_t i = 0; i < instances.size(); ++i) {
    const uint32_t flags = instances[i].flags;
    const EmulatedBlas* blas = blases[i];
    const bool recorded = blas && blasRecords.count(blas);
    const bool micromaps = blas && blas->hasMicromaps();
    const bool disable = flags & kInstanceDisableOpacityMicromaps;
    if (micromaps && disable && !(blas->buildFlags() & kBuildAllowDisableOpacityMicromaps))
      return Status::error("instances[" + std::to_string(i) +
                           "]: DISABLE_OPACITY_MICROMAPS needs a BLAS built with "
                           "ALLOW_DISABLE_OPACITY_MICROMAPS");
    uint32_t* rec = &w[OMMX_HEADER_WORDS + i * OMMX_INSTANCE_WORDS];
    // Without micromaps in play the driver decides opacity exactly; with
    // DISABLE, geometry that the driver has opaque by its micromap must come
    // back to the shader to get its own opacity.
    const bool forceBack = micromaps && disable && blas->opaqueByMicromap();
    rec[OMMX_INSTANCE_FLAGS] = (flags & 0xFFu) | (micromaps ? OMMX_INSTANCE_NEEDS_LOOKUP : 0u) |
                               (micromaps && blas->partitioned() ? OMMX_INSTANCE_REMAPS : 0u);
    if (recorded) {
      rec[OMMX_INSTANCE_GEOMETRIES] = blasRecords[blas];
      rec[OMMX_INSTANCE_GEOMETRY_COUNT] = uint32_t(blas->driverGeometries().size());
    }
    // The driver must not commit candidates the micromap says to ignore.
    uint32_t driverFlags = flags & ~kExtensionInstanceFlags;
    if (micromaps) driverFlags &= ~uint32_t(kInstanceForceOpaque);
    if (forceBack) driverFlags |= kInstanceForceNoOpaque;
    t.driverInstances_[i].flags = driverFlags & 0xFFu;
  }
  w[OMMX_HEADER_TOTAL_WORDS] = uint32_t(w.size());
  return t;
}

}  // namespace ommx
