// The host side of the emulation for one scene: what the driver must be
// given instead of the application's geometry and instance flags, and the
// table buffer (glsl/ommx/table_layout.h) lowered shaders read.
//
// 1. Describe each BLAS's geometries as you would build them natively, with
//    the VkAccelerationStructureTrianglesOpacityMicromapKHR fields where a
//    micromap is attached -> EmulatedBlas. Build the driver's BLAS with
//    driverGeometryFlags(g) in place of your geometry flags, geometries in
//    the same order.
// 2. Give your VkAccelerationStructureInstanceKHR array (extension flags
//    0x10/0x20 included) and each instance's EmulatedBlas -> SceneTables.
//    Build the driver's TLAS from driverInstances(), in the same order: a
//    ray query's instance index is the table's key.
// 3. Upload words() to the storage buffer the lowered shaders bind.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "ommx/core/micromap.h"
#include "ommx/core/status.h"
#include "ommx/core/vk_khr_opacity_micromap.h"

namespace ommx {

struct GeometryDesc {
  enum class Type { kTriangles, kAabbs };
  Type type = Type::kTriangles;
  uint32_t primitiveCount = 0;
  VkGeometryFlagsKHR flags = 0;  // the application's flags (VK_GEOMETRY_OPAQUE_BIT_KHR, ...)
  // VkAccelerationStructureTrianglesOpacityMicromapKHR, triangles only. The
  // index data is read (and copied) when the EmulatedBlas is created.
  std::optional<TrianglesOpacityMicromap> opacityMicromap;
  // EmulatedBlasOptions::partitionOpaqueTriangles only: the geometry's
  // triangle indices (its index buffer widened to 32 bits, three per
  // triangle), or empty when it is not indexed.
  std::span<const uint32_t> vertexIndices;
};

struct EmulatedBlasOptions {
  // Performance: hand the driver each micromap geometry that has triangles
  // whose micromap is entirely opaque (a FULLY_OPAQUE special index, or data
  // with every micro-triangle opaque) as two geometries: those triangles,
  // built opaque so traversal commits them without the shader, and the rest,
  // non-opaque as usual. Whole triangles move, so the mesh stays watertight.
  // Lowered shaders map geometry and primitive indices back to the
  // application's; barycentrics are unchanged. Build each driver geometry
  // from your vertex buffer with its vertexIndices (see DriverGeometry).
  // Rays for which micromaps do not apply (KHR, OpacityMicromapIdKHR false)
  // then ask the driver for every candidate, which is exact but slower.
  bool partitionOpaqueTriangles = false;
  // The partition goes through the geometry in runs of this many triangles,
  // each run becoming an opaque and a non-opaque driver geometry (either
  // left out when empty). Acceleration-structure builders that split the
  // primitive list in the order given, as lavapipe's does, would otherwise
  // see two geometries that each span the whole mesh.
  uint32_t partitionRun = 16;
};

// One geometry of the BLAS the driver builds.
struct DriverGeometry {
  enum class Kind { kPlain, kPartition };
  Kind kind = Kind::kPlain;
  uint32_t appGeometry = 0;      // the application's geometry it comes from
  VkGeometryFlagsKHR flags = 0;  // what the driver must get
  // Partitions only: the application primitive of each driver triangle, and
  // the triangles' vertex indices into the application's vertex buffer
  // (three per triangle) to build it from.
  std::vector<uint32_t> appPrimitives;
  std::vector<uint32_t> vertexIndices;

  // A partition's triangles unindexed: their vertices gathered from the
  // application's `positions` (xyz floats), three per triangle.
  Result<std::vector<float>> gatherVertices(std::span<const float> positions) const;
};

class EmulatedBlas {
 public:
  // Validates every micromap index against its micromap. buildFlags are the
  // BLAS build flags (ALLOW_DISABLE_OPACITY_MICROMAPS, ...).
  static Result<EmulatedBlas> create(std::span<const GeometryDesc> geometries,
                                     VkBuildAccelerationStructureFlagsKHR buildFlags = 0,
                                     const EmulatedBlasOptions& options = {});

  uint32_t geometryCount() const { return uint32_t(geometries_.size()); }
  bool hasMicromaps() const;
  VkBuildAccelerationStructureFlagsKHR buildFlags() const { return buildFlags_; }

  // The flags the driver's BLAS must get for geometry g: micromap geometry
  // is built non-opaque so traversal returns its candidates to the shader
  // (without partitioning; with it, see driverGeometries()).
  VkGeometryFlagsKHR driverGeometryFlags(uint32_t geometry) const;

  // The driver BLAS's geometries, in order. Without partitioning, one plain
  // entry per application geometry (build it from your data with `flags`).
  const std::vector<DriverGeometry>& driverGeometries() const { return driver_; }
  bool partitioned() const { return partitioned_; }
  // Whether some driver geometry is opaque only because its micromap is.
  bool opaqueByMicromap() const { return opaqueByMicromap_; }

  // A BLAS update that replaces geometry g's micromap binding; allowed when
  // built with ALLOW_OPACITY_MICROMAP_UPDATE (docs/semantics.md 1). Rebuild the
  // SceneTables afterwards.
  Status updateOpacityMicromap(uint32_t geometry, const TrianglesOpacityMicromap& binding);

  struct Geometry {
    GeometryDesc::Type type;
    uint32_t primitiveCount;
    VkGeometryFlagsKHR flags;
    bool hasMicromap = false;
    uint32_t indexType = kIndexTypeNone;
    std::vector<uint8_t> indices;  // densely packed copy of the application's index data
    uint32_t baseTriangle = 0;
    const Micromap* micromap = nullptr;
  };
  const std::vector<Geometry>& geometries() const { return geometries_; }

 private:
  static Status bind(Geometry& g, uint32_t index, const TrianglesOpacityMicromap& binding);
  Status makeDriverGeometries(std::span<const GeometryDesc> descs);
  std::vector<Geometry> geometries_;
  std::vector<DriverGeometry> driver_;
  bool partition_ = false;  // EmulatedBlasOptions::partitionOpaqueTriangles
  uint32_t partitionRun_ = 16;
  bool partitioned_ = false, opaqueByMicromap_ = false;
  VkBuildAccelerationStructureFlagsKHR buildFlags_ = 0;
};

class SceneTables {
 public:
  // blases[i] is the EmulatedBlas of instances[i] (null: a BLAS without
  // micromaps that the tables need not know).
  static Result<SceneTables> build(std::span<const VkAccelerationStructureInstanceKHR> instances,
                                   std::span<const EmulatedBlas* const> blases);

  // The instances the driver's TLAS must be built from: the extension's
  // flags removed, FORCE_OPAQUE removed where micromaps decide opacity,
  // FORCE_NO_OPAQUE added where DISABLE_OPACITY_MICROMAPS meets geometry
  // that is opaque only by its micromap.
  const std::vector<VkAccelerationStructureInstanceKHR>& driverInstances() const {
    return driverInstances_;
  }
  const std::vector<uint32_t>& words() const { return words_; }
  uint64_t sizeBytes() const { return words_.size() * 4; }

 private:
  std::vector<VkAccelerationStructureInstanceKHR> driverInstances_;
  std::vector<uint32_t> words_;
};

}  // namespace ommx
