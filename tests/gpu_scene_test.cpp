// Whole scenes through the runtime and the pass on lavapipe, against the CPU
// reference: the JSON scenes in tests/scenes, and large random scenes (many
// instances with transforms and flags, several geometries per BLAS, shared
// micromaps, AABBs, rays with random flags).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "gpu_fixture.h"
#include "kTraceProceedAsValueSpv.h"
#include "ommx/core/reference.h"
#include "ommx/trace/device_scene.h"
#include "ommx/trace/pipeline_trace.h"
#include "ommx/trace/scene_json.h"
#include "random_scene.h"

using namespace ommx;
using ommx::test::randomScene;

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
