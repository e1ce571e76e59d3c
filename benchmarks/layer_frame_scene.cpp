#include "layer_frame_scene.h"

#include <cmath>
#include <stdexcept>

namespace ommx::bench {
namespace {

// splitmix64: the same sequence on every platform, unlike <random>'s
// distributions.
struct Stream {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  float unit() { return float(next() >> 40) / float(1ull << 24); }
};

}  // namespace

Scene cardField(const FrameConfig& c) {
  Stream rng{c.seed};
  Scene scene;
  // One micromap triangle per card triangle; states mostly known, an eighth
  // of each kind of unknown, so that the shader still sees some candidates.
  const uint32_t triangles = 2 * c.cards;
  const uint32_t micro = 1u << (2 * c.level);
  const uint32_t bytesPer = (micro * 2 + 7) / 8;
  std::vector<MicromapTriangleKHR> records(triangles);
  std::vector<uint8_t> data(size_t(triangles) * bytesPer, 0);
  for (uint32_t t = 0; t < triangles; ++t) {
    records[t] = {t * bytesPer, uint16_t(c.level), uint16_t(kFormat4State)};
    for (uint32_t m = 0; m < micro; ++m) {
      const uint64_t r = rng.next() % 8;
      const uint8_t state = r < 3 ? 0 : r < 6 ? 1 : r == 6 ? 2 : 3;
      data[size_t(t) * bytesPer + m / 4] |= uint8_t(state << (2 * (m % 4)));
    }
  }
  const MicromapUsageKHR usage{triangles, c.level, kFormat4State};
  MicromapBuildInput input;
  input.usageCounts = std::span(&usage, 1);
  input.triangleArray = records.data();
  input.data = data;
  auto micromap = Micromap::build(input);
  if (!micromap) throw std::runtime_error("cardField: " + micromap.message());
  scene.micromaps.push_back(std::move(*micromap));

  SceneGeometry g;
  g.opaque = false;
  for (uint32_t k = 0; k < c.cards; ++k) {
    const float z = 2.0f + float(k % c.layers) * 1.1f + rng.unit() * 0.8f;
    const float x = -4.0f + rng.unit() * 8.0f, y = -2.5f + rng.unit() * 5.0f;
    const float s = 0.6f + rng.unit() * 0.6f;
    const std::array<float, 3> a{x, y, z}, b{x + s, y, z}, cc{x, y + s, z}, d{x + s, y + s, z};
    for (const auto& v : {a, b, cc, b, d, cc}) g.vertices.push_back(v);
  }
  SceneMicromapBinding binding;
  binding.micromap = 0;
  binding.indexType = kIndexTypeUint32;
  for (uint32_t t = 0; t < triangles; ++t) binding.indices.push_back(t);
  g.opacityMicromap = binding;
  SceneBlas blas;
  blas.geometries.push_back(std::move(g));
  scene.blases.push_back(std::move(blas));
  scene.instances.push_back(SceneInstance{});

  const float tanHalf = std::tan(0.5f * 1.1f);
  for (uint32_t py = 0; py < c.height; ++py)
    for (uint32_t px = 0; px < c.width; ++px) {
      SceneRay r;
      r.origin = {0, 0, -1.5f};
      const float nx = ((px + 0.5f) / c.width * 2 - 1) * tanHalf;
      const float ny = ((py + 0.5f) / c.height * 2 - 1) * tanHalf;
      const float len = std::sqrt(nx * nx + ny * ny + 1);
      r.direction = {nx / len, ny / len, 1 / len};
      r.tMax = 100;
      r.confirm = true;
      scene.rays.push_back(r);
    }
  return scene;
}

}  // namespace ommx::bench
