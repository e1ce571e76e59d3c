// Checks of raw glTF input made before tinygltf sees it. tinygltf 2.7 trusts
// much of its input: it drops a property of the wrong type without a word
// (a byteOffset of 3.5 becomes 0), indexes buffers with unchecked bufferView
// ranges, throws on a zero-length GLB buffer and reads past the end of a
// truncated BIN chunk. These checks make every document that reaches it one
// it handles correctly, and name the JSON path of whatever they refuse.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <span>
#include <string_view>

#include "ommx/core/status.h"

namespace ommx::gltf_detail {

// The chunks of a .glb after checking its header and chunk lengths.
struct GlbChunks {
  std::string_view json;
  std::span<const uint8_t> bin;  // empty when there is no BIN chunk
  bool hasBin = false;
};
Result<GlbChunks> splitGlb(std::span<const uint8_t> bytes);

// Every reference, integer, count, offset, stride and range of the core glTF
// 2.0 schema and of EXT_mesh_opacity_micromap; `glb` says whether buffers may
// use the BIN chunk (of `binBytes` bytes).
Status validateGltfJson(const nlohmann::json& doc, bool glb, uint64_t binBytes);

}  // namespace ommx::gltf_detail
