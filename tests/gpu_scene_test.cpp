// Whole scenes through the runtime and the pass on lavapipe, against the CPU
// reference: the JSON scenes in tests/scenes, and large random scenes (many
// instances with transforms and flags, several geometries per BLAS, shared
// micromaps, AABBs, rays with random flags).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>

#include "gpu_fixture.h"
#include "kTraceProceedAsValueSpv.h"
#include "ommx/core/reference.h"
#include "ommx/trace/device_scene.h"
#include "ommx/trace/pipeline_trace.h"
#include "ommx/trace/scene_json.h"

using namespace ommx;

namespace {

// What the reference saw, to show the scenes exercise every outcome.
struct Tally {
  size_t outcomes[4] = {0, 0, 0, 0};  // CandidateOutcome
  size_t aabbs = 0, committedTriangles = 0, committedAabbs = 0, ambiguous = 0;
};

void expectConforms(vk::Context& ctx, const Scene& scene, const std::string& name,
                    size_t* checked = nullptr, Tally* tally = nullptr,
                    std::span<const uint32_t> shader = {}, bool pipeline = false) {
  if (tally)
    for (const SceneRay& ray : scene.rays) {
      const ReferenceRay ref = traceReference(scene, ray);
      for (const auto& c : ref.candidates) {
        ++tally->outcomes[int(c.outcome)];
        tally->aabbs += c.type == 2;
        tally->ambiguous += c.ambiguous;
      }
      tally->committedTriangles += ref.trace.committed.type == 1;
      tally->committedAabbs += ref.trace.committed.type == 2;
    }
  auto traced =
      pipeline ? vk::tracePipelineOnDevice(ctx, scene) : vk::traceOnDevice(ctx, scene, shader);
  ASSERT_TRUE(traced.ok()) << name << ": " << traced.message();
  size_t bad = 0;
  for (uint32_t i = 0; i < traced->size(); ++i) {
    const std::string problem = checkRay(scene, i, (*traced)[i]);
    if (!problem.empty() && ++bad <= 10) ADD_FAILURE() << name << ": " << problem;
  }
  EXPECT_EQ(bad, 0u) << name << ": of " << traced->size() << " rays";
  if (checked) *checked += traced->size();
}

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

// A random scene whose rays all travel down -z through layers of geometry.
Scene randomScene(uint32_t seed, bool khr, bool enable, bool partition = false) {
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

}  // namespace

class GpuScene : public GpuTest {};

TEST_F(GpuScene, JsonScenesAgreeWithTheReference) {
  size_t scenes = 0;
  for (const auto& entry : std::filesystem::directory_iterator(OMMX_TEST_SCENE_DIR)) {
    if (entry.path().extension() != ".json") continue;
    std::ifstream in(entry.path());
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto scene = parseSceneJson(text);
    ASSERT_TRUE(scene.ok()) << entry.path() << ": " << scene.message();
    expectConforms(ctx(), *scene, entry.path().filename().string());
    ++scenes;
  }
  EXPECT_GE(scenes, 1u);
}

TEST_F(GpuScene, RandomScenesAgreeWithTheReference) {
  size_t rays = 0;
  Tally tally;
  for (uint32_t seed = 1; seed <= 4; ++seed)
    expectConforms(ctx(), randomScene(seed, false, true), "ext scene " + std::to_string(seed),
                   &rays, &tally);
  expectConforms(ctx(), randomScene(7, true, true), "khr scene, micromaps on", &rays, &tally);
  expectConforms(ctx(), randomScene(8, true, false), "khr scene, micromaps off", &rays, &tally);
  for (uint32_t seed = 11; seed <= 13; ++seed)
    expectConforms(ctx(), randomScene(seed, false, true, true),
                   "partitioned scene " + std::to_string(seed), &rays, &tally);
  expectConforms(ctx(), randomScene(14, true, true, true), "partitioned khr scene, micromaps on",
                 &rays, &tally);
  expectConforms(ctx(), randomScene(15, true, false, true), "partitioned khr scene, micromaps off",
                 &rays, &tally);
  EXPECT_EQ(rays, 11u * 4096u);
  // Not degenerate: every outcome is common, hits of both kinds are committed.
  for (int o = 0; o < 4; ++o) EXPECT_GT(tally.outcomes[o], 1000u) << toString(CandidateOutcome(o));
  EXPECT_GT(tally.aabbs, 500u);
  EXPECT_GT(tally.committedTriangles, 3000u);
  EXPECT_GT(tally.committedAabbs, 300u);
  EXPECT_LT(tally.ambiguous, rays / 50);
  std::printf(
      "reference candidates: %zu ignored, %zu culled, %zu opaque, %zu non-opaque (%zu AABB, %zu "
      "ambiguous); "
      "committed %zu triangles, %zu AABBs\n",
      tally.outcomes[0], tally.outcomes[1], tally.outcomes[2], tally.outcomes[3], tally.aabbs,
      tally.ambiguous, tally.committedTriangles, tally.committedAabbs);
}

// The pass has two forms of proceed: the application's loop condition,
// filtered in the application's loop (the default shader), and proceed as a
// value, filtered in a loop of its own (this shader). Both must conform.
TEST_F(GpuScene, ProceedAsAValueAgreesWithTheReference) {
  size_t rays = 0;
  for (uint32_t seed = 21; seed <= 22; ++seed)
    expectConforms(ctx(), randomScene(seed, false, true), "ext scene " + std::to_string(seed),
                   &rays, nullptr, kTraceProceedAsValueSpv);
  expectConforms(ctx(), randomScene(23, false, true, true), "partitioned scene 23", &rays, nullptr,
                 kTraceProceedAsValueSpv);
  EXPECT_EQ(rays, 3u * 4096u);
}

// The same random scenes through a lowered ray tracing pipeline
// (docs/ray-tracing.md): any-hit and intersection invocations are the
// candidates, closest-hit the committed hit; EXT, KHR on and off (the
// pipeline's micromap flag), partitions.
TEST_F(GpuScene, RayTracingPipelinesAgreeWithTheReference) {
  ASSERT_TRUE(ctx().hasRayTracingPipeline()) << "no VK_KHR_ray_tracing_pipeline";
  size_t rays = 0;
  Tally tally;
  for (uint32_t seed = 31; seed <= 32; ++seed)
    expectConforms(ctx(), randomScene(seed, false, true), "ext scene " + std::to_string(seed),
                   &rays, &tally, {}, true);
  expectConforms(ctx(), randomScene(33, true, false), "khr scene, micromaps off", &rays, &tally, {},
                 true);
  expectConforms(ctx(), randomScene(34, false, true, true), "partitioned scene 34", &rays, &tally,
                 {}, true);
  expectConforms(ctx(), randomScene(35, true, false, true), "partitioned khr scene, micromaps off",
                 &rays, &tally, {}, true);
  EXPECT_EQ(rays, 5u * 4096u);
  for (int o = 0; o < 4; ++o) EXPECT_GT(tally.outcomes[o], 300u) << toString(CandidateOutcome(o));
  EXPECT_GT(tally.committedAabbs, 100u);
}
