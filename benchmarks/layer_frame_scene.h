// The layer benchmark's frame: a field of alpha-tested cards (two triangles
// each, a 4-state micromap per triangle) in layers, and a grid of primary
// rays through it that confirm every candidate they are handed. Generated
// in code from a seed: no data files.
#pragma once

#include <cstdint>

#include "ommx/core/scene.h"

namespace ommx::bench {

struct FrameConfig {
  uint32_t width = 256, height = 256;  // rays
  uint32_t cards = 600, layers = 6;
  uint32_t level = 4;  // micromap subdivision level
  uint64_t seed = 20261216;
};

Scene cardField(const FrameConfig& config);

}  // namespace ommx::bench
