#include "ommx/scene_tables.h"

#include <cstring>
#include <map>
#include <string>

#include "ommx/bird_curve.h"
#include "ommx/table_layout.h"

namespace ommx {
namespace {

std::string at(uint32_t geometry) { return "geometries[" + std::to_string(geometry) + "]"; }

uint32_t indexCode(uint32_t indexType) {
  switch (indexType) {
    case kIndexTypeUint8:
      return OMMX_INDEX_CODE_UINT8;
    case kIndexTypeUint16:
      return OMMX_INDEX_CODE_UINT16;
    case kIndexTypeUint32:
      return OMMX_INDEX_CODE_UINT32;
    default:
      return OMMX_INDEX_CODE_NONE;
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
                                          VkBuildAccelerationStructureFlagsKHR buildFlags,
                                          const EmulatedBlasOptions& options) {
  EmulatedBlas blas;
  blas.buildFlags_ = buildFlags;
  blas.split_ = options.splitMicromapGeometry;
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

constexpr uint8_t kMixed = 0xFF;

// The micromap triangle's states merged bottom-up along the bird curve (a
// node's children are 4k..4k+3 one level down): every maximal uniform
// sub-triangle that is not transparent becomes a piece.
uint8_t collectPieces(const Micromap& m, uint32_t triangle, uint32_t level, uint32_t node,
                      uint32_t maxLevel, std::vector<std::pair<uint32_t, uint8_t>>& out) {
  if (level == maxLevel) return uint8_t(m.state(triangle, node));
  uint8_t child[4];
  for (uint32_t c = 0; c < 4; ++c)
    child[c] = collectPieces(m, triangle, level + 1, 4 * node + c, maxLevel, out);
  if (child[0] != kMixed && child[0] == child[1] && child[0] == child[2] && child[0] == child[3])
    return child[0];
  for (uint32_t c = 0; c < 4; ++c)
    if (child[c] != kMixed && child[c] != uint8_t(MicromapState::kTransparent))
      out.push_back(
          {(level + 1) << 25 | (4 * node + c), child[c]});  // (level, index) packed for now
  return kMixed;
}

uint32_t cellWord(uint32_t level, uint32_t index, uint8_t state) {
  const MicroTriangleCell c = birdCurveCell(index, level);
  return c.iu | c.iv << 12 | uint32_t(c.upright) << 24 | level << 25 | uint32_t(state) << 29;
}

}  // namespace

Status EmulatedBlas::makeDriverGeometries(std::span<const GeometryDesc> descs) {
  driver_.clear();
  std::map<std::pair<const Micromap*, uint32_t>, std::vector<std::pair<uint32_t, uint8_t>>> cache;
  for (uint32_t gi = 0; gi < geometries_.size(); ++gi) {
    const Geometry& g = geometries_[gi];
    if (!split_ || !g.hasMicromap) {
      DriverGeometry d;
      d.appGeometry = gi;
      d.flags = driverGeometryFlags(gi);
      driver_.push_back(std::move(d));
      continue;
    }
    const GeometryDesc& desc = descs[gi];
    const size_t needed = desc.indices.empty() ? size_t(g.primitiveCount) * 9 : 0;
    if (desc.positions.empty() || (needed && desc.positions.size() < needed) ||
        (!desc.indices.empty() && desc.indices.size() < size_t(g.primitiveCount) * 3))
      return Status::error(
          at(gi) +
          ": splitMicromapGeometry needs the triangles' positions (and indices, if indexed)");
    DriverGeometry opaque, unknown;
    opaque.kind = DriverGeometry::Kind::kOpaquePieces;
    unknown.kind = DriverGeometry::Kind::kUnknownPieces;
    opaque.appGeometry = unknown.appGeometry = gi;
    opaque.flags = g.flags | VK_GEOMETRY_OPAQUE_BIT_KHR;
    unknown.flags = g.flags & ~VkGeometryFlagsKHR(VK_GEOMETRY_OPAQUE_BIT_KHR);
    const uint32_t indexSize = indexTypeSize(g.indexType);
    for (uint32_t p = 0; p < g.primitiveCount; ++p) {
      uint32_t raw = p;
      if (indexSize) {
        raw = 0;
        std::memcpy(&raw, g.indices.data() + size_t(p) * indexSize, indexSize);
      }
      std::vector<std::pair<uint32_t, uint8_t>> special;
      const std::vector<std::pair<uint32_t, uint8_t>>* pieces;
      if (auto s = specialIndexState(raw, g.indexType)) {
        if (*s != MicromapState::kTransparent) special.push_back({0, uint8_t(*s)});
        pieces = &special;
      } else {
        const uint32_t tri = raw + g.baseTriangle;
        auto [it, added] = cache.try_emplace({g.micromap, tri});
        if (added) {
          const uint32_t level = g.micromap->triangles()[tri].subdivisionLevel;
          const uint8_t root = collectPieces(*g.micromap, tri, 0, 0, level, it->second);
          if (root != kMixed && root != uint8_t(MicromapState::kTransparent))
            it->second.push_back({0, root});
        }
        pieces = &it->second;
      }
      // The application triangle's corners.
      float v[3][3];
      for (int k = 0; k < 3; ++k) {
        const size_t vertex =
            desc.indices.empty() ? size_t(p) * 3 + k : desc.indices[size_t(p) * 3 + k];
        if (vertex * 3 + 2 >= desc.positions.size())
          return Status::error(at(gi) + ": vertex " + std::to_string(vertex) + " of triangle " +
                               std::to_string(p) + " is past the positions");
        for (int c = 0; c < 3; ++c) v[k][c] = desc.positions[vertex * 3 + c];
      }
      for (const auto& [packed, state] : *pieces) {
        const uint32_t level = packed >> 25, index = packed & 0x1FFFFFFu;
        DriverGeometry& target = state == uint8_t(MicromapState::kOpaque) ? opaque : unknown;
        for (const Barycentric& b : microTriangleVertices(index, level))
          for (int c = 0; c < 3; ++c)
            target.positions.push_back(float(v[0][c] + b.u * (double(v[1][c]) - v[0][c]) +
                                             b.v * (double(v[2][c]) - v[0][c])));
        target.pieces.push_back(p);
        target.pieces.push_back(cellWord(level, index, state));
      }
    }
    driver_.push_back(std::move(opaque));
    driver_.push_back(std::move(unknown));
  }
  return {};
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
  if (split_)
    return Status::error(
        at(geometry) +
        ": a BLAS with split micromap geometry is rebuilt, not updated, when its micromap changes");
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
  std::vector<std::pair<uint32_t, const DriverGeometry*>> piecesToWrite;
  for (const EmulatedBlas* blas : blases) {
    if (!blas || !blas->hasMicromaps() || blasRecords.count(blas)) continue;
    blasRecords[blas] = uint32_t(w.size());
    for (const DriverGeometry& d : blas->driverGeometries()) {
      const uint32_t record = uint32_t(w.size());
      w.resize(w.size() + OMMX_GEOMETRY_WORDS, 0);
      w[record + OMMX_GEOMETRY_APP_GEOMETRY] = d.appGeometry;
      if (d.kind == DriverGeometry::Kind::kPlain)
        pending.push_back({record, &blas->geometries()[d.appGeometry]});
      else
        piecesToWrite.push_back({record, &d});
      ++geometryCount;
    }
  }
  for (const auto& [record, d] : piecesToWrite) {
    w[record + OMMX_GEOMETRY_FLAGS] =
        OMMX_GEOMETRY_IS_PIECES | OMMX_GEOMETRY_HAS_MICROMAP |
        ((d->flags & VK_GEOMETRY_OPAQUE_BIT_KHR) ? OMMX_GEOMETRY_OPAQUE : 0u);
    w[record + OMMX_GEOMETRY_PRIMITIVE_COUNT] = d->primitiveCount();
    w[record + OMMX_GEOMETRY_PIECES] = uint32_t(w.size());
    w.insert(w.end(), d->pieces.begin(), d->pieces.end());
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
    if (lookup && blas->split() && (flags & kInstanceDisableOpacityMicromaps))
      return Status::error(
          "instances[" + std::to_string(i) +
          "]: DISABLE_OPACITY_MICROMAPS cannot be honoured by a BLAS with split micromap "
          "geometry; give this instance an EmulatedBlas without splitMicromapGeometry");
    rec[OMMX_INSTANCE_FLAGS] = (flags & 0xFFu) | (lookup ? OMMX_INSTANCE_NEEDS_LOOKUP : 0u) |
                               (lookup && blas->split() ? OMMX_INSTANCE_REMAPS : 0u);
    if (lookup) {
      rec[OMMX_INSTANCE_GEOMETRIES] = blasRecords[blas];
      rec[OMMX_INSTANCE_GEOMETRY_COUNT] = uint32_t(blas->driverGeometries().size());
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
