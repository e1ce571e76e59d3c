// Reading the foliage scene file (docs/foliage-scene.md) that
// `ommx-demo --export` writes: geometry, the alpha texture, the push
// constants, and the cards' micromap as VK_EXT_opacity_micromap build inputs.
#pragma once

#include <vulkan/vulkan.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace foliage {

struct Scene {
  uint32_t width = 0, height = 0;
  std::array<uint8_t, 96> params{};  // push constants of samples/shaders/foliage.comp
  uint32_t alphaSize = 0;
  std::vector<float> alpha;
  std::vector<float> cardPositions, cardUvs;  // 3 vertices a triangle
  std::vector<std::vector<float>> environment;
  std::vector<VkMicromapUsageEXT> usage;
  std::vector<VkMicromapTriangleEXT> triangles;
  std::vector<uint8_t> data;
  VkIndexType indexType = VK_INDEX_TYPE_UINT32;
  std::vector<uint8_t> indices;
  uint32_t cardTriangles() const { return uint32_t(cardPositions.size() / 9); }
};

// Throws std::runtime_error naming the file and the field at fault.
Scene readScene(const std::string& path);

}  // namespace foliage
