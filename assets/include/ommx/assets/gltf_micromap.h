// glTF 2.0 assets with the draft Khronos extension EXT_mesh_opacity_micromap.
//
// Root: "extensions": {"EXT_mesh_opacity_micromap": {"micromaps": [
//   {"data": <bufferView>, "triangles": <bufferView>,
//    "usageCounts": [..], "usageLevels": [..], "usageFormats": [..]} ]}}
// Primitive: "extensions": {"EXT_mesh_opacity_micromap": {"micromap": <index>,
//   "micromapIndices": <accessor: SCALAR BYTE/UNSIGNED_BYTE/SHORT/UNSIGNED_SHORT/
//   UNSIGNED_INT; signed types write special indices as -1..-4, unsigned ones as
//   their unsigned cast>, "micromapBaseTriangle": <uint>}}
// The stored layout is the Vulkan build input: 8-byte VkMicromapTriangleKHR
// records and LSB-first state data.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ommx/assets/bake.h"
#include "ommx/core/micromap.h"
#include "ommx/core/status.h"

namespace tinygltf {
class Model;
}

namespace ommx {

inline constexpr const char* kGltfExtension = "EXT_mesh_opacity_micromap";

// Whether `count` elements of `element` bytes, `stride` apart, starting at
// `offset`, fit in `size` bytes; without overflow for any input.
inline bool rangeFits(uint64_t offset, uint64_t count, uint64_t stride, uint64_t element,
                      uint64_t size) {
  if (count == 0) return offset <= size;
  const unsigned __int128 end =
      (unsigned __int128)offset + (unsigned __int128)(count - 1) * stride + element;
  return end <= size;
}

struct GltfMicromapBinding {
  int mesh = 0, primitive = 0;
  int micromap = -1;             // index into GltfMicromaps::micromaps
  std::vector<int64_t> indices;  // per triangle, special indices as -1..-4
  uint32_t baseTriangle = 0;
  // Index type for the Vulkan binding and the raw indices at its width.
  MicromapIndexType indexType = kIndexTypeUint32;
  std::vector<uint8_t> rawIndices;
  TrianglesOpacityMicromap binding(const std::vector<Micromap>& micromaps) const;
};

struct GltfMicromaps {
  std::vector<Micromap> micromaps;
  std::vector<GltfMicromapBinding> primitives;
};

Result<tinygltf::Model> loadGltf(const std::string& path);
Status saveGltf(const tinygltf::Model& model, const std::string& path);  // .glb: binary

// Reads and validates the extension; errors name the JSON path
// ("meshes[0].primitives[1].extensions.EXT_mesh_opacity_micromap.micromapIndices: ...").
Result<GltfMicromaps> readGltfMicromaps(const tinygltf::Model& model);

// Stores a bake as a new micromap of the asset and binds it to the primitive;
// adds the extension to extensionsUsed (never extensionsRequired).
Status addGltfMicromap(tinygltf::Model& model, int mesh, int primitive, const BakeResult& bake);

}  // namespace ommx
