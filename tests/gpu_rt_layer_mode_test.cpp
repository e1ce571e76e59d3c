// Layer mode for ray tracing pipelines on lavapipe: the pipeline lowered by
// RayTracingLowering::lowerPipeline with a RegistryBackend reads a registry
// built by hand (tests/registry_pipeline_harness.h). Each ray's stages,
// outcome and custom index must be what the C++ rules say of the records,
// for every instance flag combination over 2- and 4-state micromaps, plain
// triangles, AABBs, every legal ray flag combination, with the application's
// any-hit (accepting or ignoring) and with the supplied one.
#include <random>

#include "gpu_fixture.h"
#include "omm_harness.h"
#include "ommx/core/opacity_rules.h"
#include "registry_pipeline_harness.h"
#include "report_checks.h"
#include "test_inputs.h"

using namespace ommx;

namespace {
using namespace ommx::test;

constexpr uint32_t kLevel = 2;

struct Scene {
  Micromap fourState, twoState;
  RegScene reg;
};

// BLAS 0: a 4-state micromap on non-opaque geometry; 1: a 2-state one on
// opaque geometry; 2: a plain non-opaque triangle; 3, 4: a non-opaque and an
// opaque AABB. Every instance flag combination on the micromap BLASes, a few
// on the others, and one instance the layer did not prepare (slot 0: the
// driver's view, the driver's custom index).
std::unique_ptr<Scene> makeScene() {
  std::mt19937 rng(1234);
  auto s = std::make_unique<Scene>();
  s->fourState = randomMicromap(rng, kLevel, kFormat4State);
  s->twoState = randomMicromap(rng, kLevel, kFormat2State);
  auto micromapped = [](const Micromap* m, bool opaque) {
    RegGeometry g;
    g.opaque = opaque;
    g.hasMicromap = true;
    g.micromap = m;
    return g;
  };
  RegGeometry plain, aabb, opaqueAabb;
  aabb.aabb = opaqueAabb.aabb = true;
  opaqueAabb.opaque = true;
  s->reg.blases = {{{micromapped(&s->fourState, false)}},
                   {{micromapped(&s->twoState, true)}},
                   {{plain}},
                   {{aabb}},
                   {{opaqueAabb}}};
  auto add = [&](uint32_t blas, uint32_t flags, RegSlot slot = RegSlot::kPrepared) {
    const uint32_t i = uint32_t(s->reg.instances.size());
    s->reg.instances.push_back({blas, flags, 1000u + 7u * i, slot});
    const bool isAabb = s->reg.blases[blas].geometries[0].aabb;
    for (auto c : microTriangleCentroids(kLevel, isAabb ? 3 : ~0u))
      s->reg.points.push_back({i, 0, 0, c[0], c[1]});
  };
  for (uint32_t blas : {0u, 1u})
    for (uint32_t k = 0; k < 16; ++k) add(blas, instanceFlagCombination(k));
  for (uint32_t blas : {2u, 3u, 4u})
    for (uint32_t k : {0u, 1u, 2u, 12u}) add(blas, instanceFlagCombination(k));
  add(0, 0, RegSlot::kZero);
  return s;
}

const Scene& scene() {
  static std::unique_ptr<Scene> s = makeScene();
  return *s;
}

const RayTracingLowering& lowering() {
  static RayTracingLowering l;
  return l;
}

void expectConforms(const RegPipelineReport& r) {
  // Not degenerate: every outcome occurs, and custom indices came from records.
  expectMatchesRules(r);
  EXPECT_GT(r.appCustomIndices, 0u);
  EXPECT_GT(r.intersectionCalls, 0u);
}

}  // namespace

class GpuRayTracingLayerMode : public GpuTest {};

TEST_F(GpuRayTracingLayerMode, ApplicationAnyHitAccepting) {
  RegPipelineRun run;
  run.rayFlags = rayFlagCombinations();
  run.anyHitPolicy = 0;
  const RegPipelineReport r = runRegistryPipeline(ctx(), lowering(), scene().reg, run);
  expectConforms(r);
  EXPECT_GT(r.anyHitCalls, 0u);
  EXPECT_EQ(r.suppliedAnyHits, 0u);
}

TEST_F(GpuRayTracingLayerMode, ApplicationAnyHitIgnoring) {
  RegPipelineRun run;
  run.rayFlags = rayFlagCombinations();
  run.anyHitPolicy = 1;
  expectConforms(runRegistryPipeline(ctx(), lowering(), scene().reg, run));
}

// Triangle groups without an any-hit get the supplied one, which classifies
// through the registry; the procedural group culls in its intersection
// prologue alone.
TEST_F(GpuRayTracingLayerMode, SuppliedAnyHit) {
  RegPipelineRun run;
  run.rayFlags = rayFlagCombinations();
  run.applicationAnyHit = false;
  const RegPipelineReport r = runRegistryPipeline(ctx(), lowering(), scene().reg, run);
  expectConforms(r);
  EXPECT_EQ(r.suppliedAnyHits, 1u);
  EXPECT_EQ(r.anyHitCalls, 0u);
}

// The hit groups from a library lowered in layer mode on its own.
TEST_F(GpuRayTracingLayerMode, HitGroupsFromALibrary) {
  RegPipelineRun run;
  run.rayFlags = rayFlagCombinations();
  run.asLibraries = true;
  run.applicationAnyHit = false;
  expectConforms(runRegistryPipeline(ctx(), lowering(), scene().reg, run));
}

// Without the pipeline's micromap opt-in, micromap geometry is classified by
// its opacity flag (the registry's record), not by its micromap.
TEST_F(GpuRayTracingLayerMode, PipelineWithoutMicromaps) {
  RegPipelineRun run;
  run.rayFlags = rayFlagCombinations();
  run.micromapsEnabled = false;
  const RegPipelineReport r = runRegistryPipeline(ctx(), lowering(), scene().reg, run);
  expectMatchesRules(r, {CandidateOutcome::kCulled});
  EXPECT_EQ(r.perOutcome[uint32_t(CandidateOutcome::kIgnored)], 0u);
}

// A BLAS entry of AABBs without geometry records (what the layer wrote
// before it recorded AABB BLASes too): the intersection prologue cannot
// cull its AABBs, so CullNoOpaque rays reach the intersection shader of
// non-opaque ones; the any-hit prologue culls them where the group has an
// any-hit (the application's). Everything else still follows the rules.
TEST_F(GpuRayTracingLayerMode, AabbsWithoutRecordsAreNotCulledByTheIntersectionPrologue) {
  RegScene reg = scene().reg;
  for (RegBlas& b : reg.blases)
    if (b.geometries[0].aabb) b.recordGeometryCount = 0;
  for (bool applicationAnyHit : {true, false}) {
    SCOPED_TRACE(applicationAnyHit ? "application any-hit" : "no any-hit");
    RegPipelineRun run;
    run.rayFlags = rayFlagCombinations();
    run.applicationAnyHit = applicationAnyHit;
    const RegPipelineReport r = runRegistryPipeline(ctx(), lowering(), reg, run);
    expectConforms(r);
    EXPECT_GT(r.undescribedAabbRays, 0u);
  }
}
