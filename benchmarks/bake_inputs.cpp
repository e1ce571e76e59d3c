#include "bake_inputs.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace ommx::bench {
namespace {

// A 32-bit integer mixer (xor-shift / multiply rounds): lattice values that
// do not depend on any library's random engine.
uint32_t mix(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

double lattice(uint32_t octave, uint32_t ix, uint32_t iy) {
  return mix(mix(mix(octave) ^ ix) ^ iy) / 4294967296.0;
}

// Value noise with `freq` cells per unit, periodic in both axes.
double valueNoise(uint32_t octave, uint32_t freq, double u, double v) {
  const double x = u * freq, y = v * freq;
  const double fx = std::floor(x), fy = std::floor(y);
  const double sx = x - fx, sy = y - fy;
  const auto wrap = [&](double i) { return uint32_t(int64_t(i) % freq + freq) % freq; };
  const uint32_t x0 = wrap(fx), x1 = wrap(fx + 1), y0 = wrap(fy), y1 = wrap(fy + 1);
  const double wx = sx * sx * (3 - 2 * sx), wy = sy * sy * (3 - 2 * sy);
  const double a = lattice(octave, x0, y0), b = lattice(octave, x1, y0);
  const double c = lattice(octave, x0, y1), d = lattice(octave, x1, y1);
  return (a + (b - a) * wx) * (1 - wy) + (c + (d - c) * wx) * wy;
}

struct Vec {
  double x, y;
};

// Signed distance-like value in texels: positive inside one leaf.
struct Leaf {
  Vec base, tip;
  double halfWidth;
  Vec holes[3];
  double holeRadius[3];

  double inside(Vec p) const {
    const double ax = tip.x - base.x, ay = tip.y - base.y;
    const double length = std::hypot(ax, ay);
    const double dx = ax / length, dy = ay / length;
    const double along = (p.x - base.x) * dx + (p.y - base.y) * dy;
    const double across = -(p.x - base.x) * dy + (p.y - base.y) * dx;
    const double t = along / length;
    double d;
    if (t <= 0 || t >= 1) {
      d = -std::hypot(t <= 0 ? along : along - length, across);
    } else {
      // A pointed blade with 11 serrations a side.
      const double w = halfWidth * std::pow(std::sin(std::numbers::pi * t), 0.75) *
                       (1 + 0.05 * std::sin(2 * std::numbers::pi * 11 * t));
      d = w - std::fabs(across);
    }
    for (int i = 0; i < 3; ++i)
      d = std::min(d, std::hypot(p.x - holes[i].x, p.y - holes[i].y) - holeRadius[i]);
    // The stem: 25 texels back from the base, 2 texels either side.
    const double back = std::clamp(-along, 0.0, 25.0);
    const double stem = 2 - std::hypot(p.x - (base.x - back * dx), p.y - (base.y - back * dy));
    return std::max(d, stem);
  }
};

// A width x height texture whose texel (x, y) is alphaAt(x, y), row-major.
template <class AlphaAt>
AlphaImage texture(uint32_t width, uint32_t height, AlphaAt&& alphaAt) {
  AlphaImage img;
  img.width = width, img.height = height;
  img.alpha.resize(size_t(width) * height);
  for (uint32_t y = 0; y < height; ++y)
    for (uint32_t x = 0; x < width; ++x) img.alpha[size_t(y) * width + x] = alphaAt(x, y);
  return img;
}

}  // namespace

AlphaImage circleTexture(uint32_t size) {
  return texture(size, size, [&](uint32_t x, uint32_t y) {
    // float arithmetic: bit-exact with the texture the recorded SDK figures used.
    const float u = (x + 0.5f) / float(size) - 0.5f, v = (y + 0.5f) / float(size) - 0.5f;
    const float r = std::sqrt(u * u + v * v);
    return std::clamp(0.5f + (0.4f - r) * 64.0f, 0.0f, 1.0f);
  });
}

AlphaImage noiseTexture(uint32_t size) {
  return texture(size, size, [&](uint32_t x, uint32_t y) {
    const double u = (x + 0.5) / size, v = (y + 0.5) / size;
    double n = 0, amplitude = 0.5;
    for (uint32_t o = 0; o < 4; ++o, amplitude /= 2) n += amplitude * valueNoise(o, 8u << o, u, v);
    return float(std::clamp((n - 0.47) * 6 + 0.5, 0.0, 1.0));
  });
}

AlphaImage leafTexture(uint32_t width, uint32_t height, float alphaFactor) {
  // Laid out for 512x256 in texels; other sizes scale it.
  const double sx = width / 512.0, sy = height / 256.0;
  const Leaf leaves[2] = {
      {{30, 226}, {232, 30}, 56, {{120, 140}, {160, 95}, {95, 175}}, {9, 6, 4}},
      {{284, 70}, {494, 206}, 46, {{380, 130}, {420, 160}, {350, 110}}, {7, 11, 5}},
  };
  return texture(width, height, [&](uint32_t x, uint32_t y) {
    const Vec p{(x + 0.5) / sx, (y + 0.5) / sy};
    const double d = std::max(leaves[0].inside(p), leaves[1].inside(p));
    const double edge = std::clamp(0.5 + d / 2.5, 0.0, 1.0);
    const double body = 0.75 + 0.25 * valueNoise(7, 16, (x + 0.5) / width, (y + 0.5) / height);
    return float(edge * body * alphaFactor);
  });
}

UvMesh gridMesh(uint32_t n) {
  UvMesh g;
  for (uint32_t j = 0; j <= n; ++j)
    for (uint32_t i = 0; i <= n; ++i)
      g.uvs.push_back(float(i) / float(n)), g.uvs.push_back(float(j) / float(n));
  for (uint32_t j = 0; j < n; ++j)
    for (uint32_t i = 0; i < n; ++i) {
      const uint32_t a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      g.indices.insert(g.indices.end(), {a, b, c, b, d, c});
    }
  return g;
}

UvMesh cardMesh(uint32_t cards, uint32_t seed) {
  UvMesh m;
  Stream rng{seed};
  for (uint32_t k = 0; k < cards; ++k) {
    const double scale = std::exp2(-3 + 4 * rng.unit());
    const double angle = 2 * std::numbers::pi * rng.unit();
    const double ox = -2 + 5 * rng.unit(), oy = -2 + 5 * rng.unit();
    const double c = std::cos(angle) * scale, s = std::sin(angle) * scale;
    const uint32_t first = uint32_t(m.uvs.size() / 2);
    for (const auto [x, y] : {Vec{0, 0}, Vec{1, 0}, Vec{1, 1}, Vec{0, 1}}) {
      m.uvs.push_back(float(ox + c * x - s * y));
      m.uvs.push_back(float(oy + s * x + c * y));
    }
    m.indices.insert(m.indices.end(), {first, first + 1, first + 2, first, first + 2, first + 3});
  }
  return m;
}

double fractionAbove(const AlphaImage& image, float threshold) {
  const auto n =
      std::count_if(image.alpha.begin(), image.alpha.end(), [&](float a) { return a > threshold; });
  return double(n) / double(image.alpha.size());
}

}  // namespace ommx::bench
