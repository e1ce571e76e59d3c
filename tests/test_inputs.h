// Inputs the GPU conformance tests share (test-only): random micromaps and
// the flag combinations every case is run under.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <initializer_list>
#include <random>
#include <span>
#include <vector>

#include "ommx/core/micromap.h"
#include "ommx/core/vk_khr_opacity_micromap.h"

namespace ommx::test {

// A micromap of `count` triangles at `level` in `format` with random states.
inline Micromap randomMicromap(std::mt19937& rng, uint32_t level, uint32_t format,
                               uint32_t count = 1) {
  const uint64_t bytes = triangleDataSize(level, format);
  std::vector<uint8_t> data(bytes * count);
  for (auto& b : data) b = uint8_t(rng());
  std::vector<MicromapTriangleKHR> tris;
  for (uint32_t i = 0; i < count; ++i)
    tris.push_back({uint32_t(i * bytes), uint16_t(level), uint16_t(format)});
  const MicromapUsageKHR usage{count, level, format};
  auto m = Micromap::build({std::span(&usage, 1), tris.data(), 8, data});
  EXPECT_TRUE(m.ok()) << m.message();
  return std::move(*m);
}

// Every legal combination of the opacity ray flags (at most one of Opaque,
// NoOpaque, CullOpaque, CullNoOpaque) with 0x400 and each of `extras`
// (TerminateOnFirstHit by default; pipelines add SkipClosestHitShader).
inline std::vector<uint32_t> rayFlagCombinations(std::initializer_list<uint32_t> extras = {0u,
                                                                                           0x4u}) {
  std::vector<uint32_t> out;
  for (uint32_t opacity : {0u, 0x1u, 0x2u, 0x40u, 0x80u})
    for (uint32_t force2 : {0u, 0x400u})
      for (uint32_t extra : extras) out.push_back(opacity | force2 | extra);
  return out;
}

// The four instance flags of docs/semantics.md section 4, combination k of 16.
inline uint32_t instanceFlagCombination(uint32_t k) {
  return ((k & 1) ? uint32_t(kInstanceForceOpaque) : 0u) |
         ((k & 2) ? uint32_t(kInstanceForceNoOpaque) : 0u) |
         ((k & 4) ? uint32_t(kInstanceForceOpacityMicromap2State) : 0u) |
         ((k & 8) ? uint32_t(kInstanceDisableOpacityMicromaps) : 0u);
}

// A random one-triangle micromap at each level from `first` to `last`, the
// 2-state ones first, then the 4-state ones.
inline std::vector<Micromap> randomMicromapsAtLevels(std::mt19937& rng, uint32_t first,
                                                     uint32_t last) {
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    for (uint32_t level = first; level <= last; ++level)
      micromaps.push_back(randomMicromap(rng, level, format));
  return micromaps;
}

}  // namespace ommx::test
