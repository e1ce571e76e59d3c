// The baker's debug picture (declared in ommx/bake.h).
#include <stb_image_write.h>

#include <algorithm>
#include <cmath>

#include "ommx/assets/bake.h"
#include "ommx/core/bird_curve.h"

namespace ommx {

Status writeBakeDebugPng(const std::string& path, const BakeMesh& mesh, const AlphaTest& test,
                         const BakeResult& result, uint32_t size) {
  if (mesh.mips.empty()) return Status::error("debug picture: no texture");
  const AlphaImage& image = mesh.mips[std::min<size_t>(test.mipLevel, mesh.mips.size() - 1)];
  std::vector<uint8_t> rgb(size_t(size) * size * 3);
  for (uint32_t y = 0; y < size; ++y)
    for (uint32_t x = 0; x < size; ++x) {
      const float a = sampleAlpha(image, test, (x + 0.5) / size, (y + 0.5) / size);
      const uint8_t g = uint8_t(std::clamp(a, 0.0f, 1.0f) * 160 + 40);
      uint8_t* p = &rgb[(size_t(y) * size + x) * 3];
      p[0] = p[1] = p[2] = g;
    }
  auto micromap = result.micromap();
  if (!micromap) return micromap.status();
  static const uint8_t colours[4][3] = {{40, 80, 255}, {40, 220, 60}, {255, 60, 40}, {255, 170, 0}};
  const size_t triangles = result.signedIndices.size();
  auto vertex = [&](size_t i) -> uint32_t {
    if (!mesh.indices32.empty()) return mesh.indices32[i];
    if (!mesh.indices16.empty()) return mesh.indices16[i];
    return uint32_t(i);
  };
  for (size_t t = 0; t < triangles; ++t) {
    double px[3], py[3];
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = vertex(3 * t + k);
      px[k] = mesh.uvs[2 * v] * size, py[k] = mesh.uvs[2 * v + 1] * size;
    }
    const double det = (px[1] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (py[1] - py[0]);
    if (std::fabs(det) < 1e-12) continue;
    const int x0 = std::max(0, int(std::floor(std::min({px[0], px[1], px[2]})))),
              x1 = std::min(int(size) - 1, int(std::ceil(std::max({px[0], px[1], px[2]}))));
    const int y0 = std::max(0, int(std::floor(std::min({py[0], py[1], py[2]})))),
              y1 = std::min(int(size) - 1, int(std::ceil(std::max({py[0], py[1], py[2]}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double cx = x + 0.5, cy = y + 0.5;
        const double u = ((cx - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (cy - py[0])) / det;
        const double v = ((px[1] - px[0]) * (cy - py[0]) - (cx - px[0]) * (py[1] - py[0])) / det;
        if (u < 0 || v < 0 || u + v > 1) continue;
        const int64_t idx = result.signedIndices[t];
        const uint32_t state = idx < 0
                                   ? uint32_t(-1 - idx)
                                   : uint32_t(micromap->stateAt(uint32_t(idx), float(u), float(v)));
        uint8_t* p = &rgb[(size_t(y) * size + x) * 3];
        for (int c = 0; c < 3; ++c) p[c] = uint8_t((p[c] + colours[state][c]) / 2);
      }
  }
  if (!stbi_write_png(path.c_str(), int(size), int(size), 3, rgb.data(), int(size) * 3))
    return Status::error("debug picture: cannot write '" + path + "'");
  return {};
}

}  // namespace ommx
