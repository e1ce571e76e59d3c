// The baking benchmark's inputs, generated in code so the repository needs
// no data files: the circle and noise textures with the 100x100-quad grid,
// and a foliage-card mesh over a procedural leaf texture. Everything is
// deterministic (fixed integer hashes, no std:: random distributions, whose
// output differs between standard libraries).
#pragma once

#include <cstdint>
#include <vector>

#include "ommx/assets/bake.h"

namespace ommx::bench {

// splitmix64: a deterministic stream of random numbers, the same across
// standard libraries (for the card layout and the benchmark's hit points).
struct Stream {
  uint64_t state;
  uint64_t next() {
    uint64_t z = (state += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  double unit() { return double(next() >> 11) / 9007199254740992.0; }  // [0, 1)
};

struct UvMesh {
  std::vector<float> uvs;         // two floats per vertex
  std::vector<uint32_t> indices;  // three per triangle
};

// alpha = clamp(0.5 + (0.4 - r) * 64, 0, 1), r = distance of the texel centre
// from UV (0.5, 0.5): a disc with a soft edge ~16 texels wide at 1024^2.
AlphaImage circleTexture(uint32_t size = 1024);

// 4 octaves of value noise (8, 16, 32, 64 lattice cells per unit UV,
// amplitudes 0.5, 0.25, 0.125, 0.0625, smoothstep-interpolated hashed
// lattice values in [0, 1)), alpha = clamp((n - 0.47) * 6 + 0.5, 0, 1).
AlphaImage noiseTexture(uint32_t size = 1024);

// Two serrated leaves with stems and a few holes on a transparent
// background, soft (antialiased) edges about 2.5 texels wide, interior
// alpha 0.75..1 with noise; times `alphaFactor` (glTF's baseColorFactor
// alpha). 512x256 by default.
AlphaImage leafTexture(uint32_t width = 512, uint32_t height = 256, float alphaFactor = 0.9f);

// A grid of n x n quads over UV [0,1]^2, vertex (i, j) at UV (i/n, j/n),
// each quad split into two triangles.
UvMesh gridMesh(uint32_t n = 100);

// `cards` quads (two triangles each) whose UV rectangles are rotated,
// scaled by 1/8..2 texture periods (log-uniform) and placed anywhere in
// [-2, 3]^2, so they span the texture, wrap and mirror, and range over 5
// subdivision levels' worth of texel footprint.
UvMesh cardMesh(uint32_t cards = 300, uint32_t seed = 13);

// Fraction of texels with alpha above `threshold`.
double fractionAbove(const AlphaImage& image, float threshold);

}  // namespace ommx::bench
