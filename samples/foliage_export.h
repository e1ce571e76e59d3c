// ommx-demo --export: the foliage scene and its baked micromap in the file
// format of docs/foliage-scene.md, for programs that render it with
// VK_EXT_opacity_micromap alone (samples/foliage_ext).
#pragma once

#include <span>
#include <string>
#include <vector>

#include "ommx/assets/bake.h"
#include "ommx/core/status.h"

namespace ommx {

struct FoliageExport {
  uint32_t width = 0, height = 0;
  std::span<const uint8_t> params;  // the shader's 96-byte push-constant block
  uint32_t alphaSize = 0;
  std::span<const float> alpha;  // alphaSize^2 texels
  std::span<const float> cardPositions, cardUvs;
  std::vector<std::vector<float>> environment;  // per geometry: xyz per vertex
  const BakeResult* bake = nullptr;             // the cards' micromap
};

Status writeFoliageScene(const std::string& path, const FoliageExport& scene);

}  // namespace ommx
