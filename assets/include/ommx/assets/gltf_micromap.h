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
#include <span>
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

struct GltfLoadOptions {
  // Images are decoded whole into memory; a larger one is refused before it
  // is decoded, naming its size.
  uint64_t maxImageTexels = uint64_t(1) << 26;
  // Whether buffers and images may name files (relative to the asset's
  // folder); without, only data URIs and the .glb BIN chunk are read.
  bool externalFiles = true;
};

// Loads a .gltf or .glb (by extension). The document is checked before
// tinygltf parses it: every index, integer, offset, stride and range of the
// core schema, the .glb chunk layout and data URIs, each error naming its
// JSON path ("bufferViews[1].byteOffset: expected an integer, got 3.5").
Result<tinygltf::Model> loadGltf(const std::string& path, const GltfLoadOptions& options = {});
// The same from memory: a .glb when `binary`, else glTF JSON text.
Result<tinygltf::Model> loadGltfFromMemory(std::span<const uint8_t> bytes, bool binary,
                                           const std::string& baseDir,
                                           const GltfLoadOptions& options = {});
Status saveGltf(const tinygltf::Model& model, const std::string& path);  // .glb: binary
// The .glb saveGltf would write (buffers and images embedded), in memory.
Result<std::string> gltfToGlb(const tinygltf::Model& model);

// What ommx-bake bakes for one primitive, read from its material (glTF
// defaults for whatever is absent: a texture without a sampler repeats and
// filters linearly, baseColorFactor alpha 1, alphaCutoff 0.5, TEXCOORD_0).
struct GltfBakeInput {
  bool bake = false;  // false: not alphaMode MASK, or it already has a micromap
  std::vector<float> uvs;
  std::vector<uint32_t> indices;  // empty: non-indexed
  AlphaImage alpha;               // base colour texture alpha times baseColorFactor alpha
  AlphaTest test;
  bool vertexColors = false;  // COLOR_0 present: its alpha is not part of the bake
  BakeMesh mesh() const { return {uvs, indices, {}, std::span(&alpha, 1)}; }
};
// Checks every index it follows (material, texture, sampler, image,
// accessors, buffer views, buffers) and names the JSON path of a bad one.
Result<GltfBakeInput> readGltfBakeInput(const tinygltf::Model& model, size_t mesh,
                                        size_t primitive);

// Reads and validates the extension; errors name the JSON path
// ("meshes[0].primitives[1].extensions.EXT_mesh_opacity_micromap.micromapIndices: ...").
Result<GltfMicromaps> readGltfMicromaps(const tinygltf::Model& model);

// Stores a bake as a new micromap of the asset and binds it to the primitive;
// adds the extension to extensionsUsed (never extensionsRequired).
Status addGltfMicromap(tinygltf::Model& model, int mesh, int primitive, const BakeResult& bake);

}  // namespace ommx
