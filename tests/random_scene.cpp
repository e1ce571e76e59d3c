#include "random_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

namespace ommx::test {
namespace {

Micromap randomMicromap(std::mt19937& rng, uint32_t triangles, uint32_t maxLevel, bool lossy) {
  std::vector<MicromapTriangleKHR> records;
  std::vector<uint8_t> data;
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> histogram;
  for (uint32_t t = 0; t < triangles; ++t) {
    const uint32_t level = rng() % (maxLevel + 1), format = 1 + rng() % 2;
    records.push_back({uint32_t(data.size()), uint16_t(level), uint16_t(format)});
    for (uint64_t b = 0; b < triangleDataSize(level, format); ++b) data.push_back(uint8_t(rng()));
    ++histogram[{level, format}];
  }
  std::vector<MicromapUsageKHR> usage;
  for (auto& [k, n] : histogram) usage.push_back({n, k.first, k.second});
  auto m = Micromap::build({usage, records.data(), 8, data, lossy});
  EXPECT_TRUE(m.ok()) << m.message();
  return std::move(*m);
}

}  // namespace

Scene randomScene(uint32_t seed, bool khr, bool enable, bool partition) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  Scene s;
  s.khr = khr;
  s.enableOpacityMicromap = enable;
  for (int m = 0; m < 3; ++m) s.micromaps.push_back(randomMicromap(rng, 6, 6, m == 2));
  // BLASes 0..3: triangles, several geometries, micromaps shared; 4: AABBs.
  for (int b = 0; b < 4; ++b) {
    SceneBlas blas;
    blas.buildFlags = kBuildAllowDisableOpacityMicromaps;
    blas.partitionOpaqueTriangles = partition;
    const int geometries = 1 + int(rng() % 3);
    for (int g = 0; g < geometries; ++g) {
      SceneGeometry geo;
      geo.opaque = rng() % 2;
      const int tris = 1 + int(rng() % 6);
      for (int t = 0; t < tris; ++t) {
        const float x = unit(rng) * 3, y = unit(rng) * 3, z = unit(rng) * 2;
        const float sx = 0.5f + unit(rng) * 2, sy = 0.5f + unit(rng) * 2;
        const bool flip = rng() % 2;
        geo.vertices.push_back({x, y, z});
        geo.vertices.push_back(flip ? std::array<float, 3>{x, y + sy, z}
                                    : std::array<float, 3>{x + sx, y, z});
        geo.vertices.push_back(flip ? std::array<float, 3>{x + sx, y, z}
                                    : std::array<float, 3>{x, y + sy, z});
      }
      if (rng() % 4 != 0) {
        SceneMicromapBinding mb;
        const int which = int(rng() % 4);  // 3: a null micromap with special indices only
        mb.micromap = which == 3 ? -1 : which;
        const uint32_t types[] = {kIndexTypeUint8, kIndexTypeUint16, kIndexTypeUint32,
                                  kIndexTypeNone};
        mb.indexType = which == 3 ? kIndexTypeUint16 : types[rng() % 4];
        const uint32_t available = which == 3 ? 0 : s.micromaps[size_t(which)].triangleCount();
        if (mb.indexType == kIndexTypeNone) {
          mb.baseTriangle = available > uint32_t(tris) ? rng() % (available - tris + 1) : 0;
          if (uint32_t(tris) > available) mb.indexType = kIndexTypeUint32;
        }
        if (mb.indexType != kIndexTypeNone) {
          mb.baseTriangle = available ? rng() % 2 : 0;
          for (int t = 0; t < tris; ++t) {
            if (partition && rng() % 4 == 0)
              mb.indices.push_back(-2);  // FULLY_OPAQUE: the partition's own case
            else if (which == 3 || rng() % 4 == 0)
              mb.indices.push_back(-1 - int64_t(rng() % 4));
            else
              mb.indices.push_back(int64_t(rng() % (available - mb.baseTriangle)));
          }
        }
        geo.opacityMicromap = mb;
      }
      blas.geometries.push_back(std::move(geo));
    }
    s.blases.push_back(std::move(blas));
  }
  SceneBlas boxes;
  for (int g = 0; g < 2; ++g) {
    SceneGeometry geo;
    geo.aabbs = true;
    geo.opaque = g == 0;
    for (int k = 0; k < 3; ++k) {
      const float x = unit(rng) * 3, y = unit(rng) * 3, z = unit(rng) * 2;
      geo.boxes.push_back({x, y, z, x + 0.3f + unit(rng), y + 0.3f + unit(rng), z + 0.2f});
    }
    boxes.geometries.push_back(std::move(geo));
  }
  s.blases.push_back(std::move(boxes));

  // 24 instances: rotations about z, translations, every flag pattern.
  for (uint32_t i = 0; i < 24; ++i) {
    SceneInstance inst;
    inst.blas = i % 5;
    const float a = unit(rng) * 6.2831853f, c = std::cos(a), sn = std::sin(a);
    inst.transform = {
        {{c, -sn, 0, unit(rng) * 4}, {sn, c, 0, unit(rng) * 4}, {0, 0, 1, -float(i % 6) * 2.5f}}};
    inst.flags = rng() % 64;
    if (inst.flags & kInstanceForceOpaque && inst.flags & kInstanceForceNoOpaque)
      inst.flags &= ~kInstanceForceNoOpaque;
    inst.mask = rng() % 8 == 0 ? 0x2 : 0xFF;
    s.instances.push_back(inst);
  }
  const uint32_t opacity[] = {0, kRayOpaque, kRayNoOpaque, kRayCullOpaque, kRayCullNoOpaque};
  for (int r = 0; r < 4096; ++r) {
    SceneRay ray;
    ray.origin = {unit(rng) * 7 - 1, unit(rng) * 7 - 1, 5};
    ray.direction = {(unit(rng) - 0.5f) * 0.2f, (unit(rng) - 0.5f) * 0.2f, -1};
    ray.tMin = rng() % 8 == 0 ? 2.0f : 0.0f;
    ray.tMax = rng() % 8 == 0 ? 6.0f : 30.0f;
    auto maybe = [&](uint32_t oneIn, uint32_t flag) { return rng() % oneIn == 0 ? flag : 0u; };
    ray.flags = opacity[rng() % 5] | maybe(2, kRayForceOpacityMicromap2State) |
                maybe(6, kRayTerminateOnFirstHit) | maybe(8, kRayCullBackFacingTriangles) |
                maybe(8, kRayCullFrontFacingTriangles) | maybe(10, kRaySkipAabbs) |
                maybe(16, kRaySkipTriangles);
    ray.cullMask = rng() % 6 == 0 ? 0xFD : 0xFF;
    ray.confirm = rng() % 2;
    s.rays.push_back(ray);
  }
  return s;
}

}  // namespace ommx::test
