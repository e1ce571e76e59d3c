// Ray tracing pipelines under emulated micromaps, end to end on lavapipe: the
// application's stages go through RayTracingLowering::lowerPipeline, the
// scene through EmulatedBlas/SceneTables, and every ray's record (which
// stages ran, with which flags, attributes and indices) must be what the C++
// rules say a native implementation does.
#include <cstring>
#include <random>

#include "flag_matrix.h"
#include "gpu_fixture.h"
#include "kOmmPipelineAnyHitFloatsSpv.h"
#include "kOmmPipelineAnyHitStructSpv.h"
#include "kOmmPipelineConstOpaque2StateSpv.h"
#include "omm_pipeline_harness.h"
#include "ommx/core/micromap.h"
#include "ommx/core/opacity_rules.h"
#include "ray_tracing_stage_sources.h"
#include "report_checks.h"
#include "test_inputs.h"

using namespace ommx;

namespace {
using namespace ommx::test;

// AABBs and plain triangles (no micromap), opaque or not, under every
// combination of the instance opacity overrides.
std::vector<OmmTarget> plainTargets() {
  std::vector<OmmTarget> targets;
  for (bool aabb : {false, true})
    for (bool opaque : {false, true})
      for (uint32_t inst : {0u, uint32_t(kInstanceForceOpaque), uint32_t(kInstanceForceNoOpaque)}) {
        OmmTarget t;
        t.geometry.type = aabb ? GeometryDesc::Type::kAabbs : GeometryDesc::Type::kTriangles;
        t.geometry.primitiveCount = 1;
        t.geometry.flags = opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
        t.instanceFlags = inst;
        t.points = microTriangleCentroids(2);
        targets.push_back(std::move(t));
      }
  return targets;
}

}  // namespace

class GpuPipeline : public GpuTest {
 protected:
  void SetUp() override {
    GpuTest::SetUp();
    if (HasFatalFailure()) return;
    ASSERT_TRUE(ctx().hasRayTracingPipeline())
        << "lavapipe has no VK_KHR_ray_tracing_pipeline (Mesa >= 25 from bookworm-backports)";
  }

  void expectAllMatch(const OmmPipelineReport& r, bool expectIgnored = true) {
    // The cases are not degenerate: the outcomes occur.
    if (expectIgnored)
      expectMatchesRules(r);
    else
      expectMatchesRules(
          r, {CandidateOutcome::kCulled, CandidateOutcome::kOpaque, CandidateOutcome::kNonOpaque});
  }

  RayTracingLowering lowering_;
};

// The conformance shape: the application's any-hit records that it ran and
// never confirms (ignoreIntersectionEXT), so 0 ignored/culled, "any-hit ran"
// non-opaque, closest-hit opaque.
TEST_F(GpuPipeline, EveryFlagCombinationAtLevels0To8) {
  std::mt19937 rng(41);
  const std::vector<Micromap> micromaps = randomMicromapsAtLevels(rng, 0, 8);
  OmmPipelineRun run;
  run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
  const auto r = runOmmPipeline(ctx(), lowering_, flagMatrixTargets(micromaps, 8), run);
  expectAllMatch(r);
  EXPECT_EQ(r.suppliedAnyHits, 0u);
  EXPECT_GT(r.anyHitCalls, 0u);
}

// An any-hit that accepts, and one that terminates: the committed hit reaches
// closest-hit; opaque micro-triangles still never run it.
TEST_F(GpuPipeline, AnyHitAcceptsOrTerminates) {
  std::mt19937 rng(42);
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    micromaps.push_back(randomMicromap(rng, 3, format));
  for (uint32_t policy : {0u, 2u}) {
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
    run.anyHitPolicy = policy;
    SCOPED_TRACE(policy == 0 ? "accept" : "terminateRayEXT");
    expectAllMatch(runOmmPipeline(ctx(), lowering_, flagMatrixTargets(micromaps, 16), run));
  }
}

// The hit attribute declared as HLSL does (a struct around a float2) or as
// a struct of two floats: the prologue reads the barycentrics from it, so a
// wrong read would classify the wrong micro-triangle.
TEST_F(GpuPipeline, HitAttributesThatBeginWithTheBarycentrics) {
  std::mt19937 rng(47);
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    micromaps.push_back(randomMicromap(rng, 5, format));
  for (auto [name, spirv] :
       {std::pair{"struct { vec2 }", std::span<const uint32_t>(kOmmPipelineAnyHitStructSpv)},
        std::pair{"struct { float, float }",
                  std::span<const uint32_t>(kOmmPipelineAnyHitFloatsSpv)}}) {
    SCOPED_TRACE(name);
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u});
    run.anyHit = spirv;
    const auto r = runOmmPipeline(ctx(), lowering_, flagMatrixTargets(micromaps, 16), run);
    expectAllMatch(r);
    EXPECT_GT(r.anyHitCalls, 0u);
  }
}

namespace {

// The pipeline shape's any-hit (tests/shaders/rt/omm_pipeline.rahit) with
// another hit attribute declaration; `intact` is a bool expression of it
// that must hold, else the call counts 1000 (an any-hit ran 1000x mismatch).
std::vector<uint32_t> anyHitDeclaring(const std::string& declaration,
                                      const std::string& intact = "true") {
  return compileStage(R"(#version 460
#extension GL_GOOGLE_include_directive : require
#include "omm_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
)" + declaration + R"(
void main() {
  atomicAdd(records[ommRecord() + 1u], ()" +
                          intact + R"() ? 1u : 1000u);
  records[ommRecord() + 2u] = gl_IncomingRayFlagsEXT;
  if (push.anyHitPolicy == 1u) ignoreIntersectionEXT;
  if (push.anyHitPolicy == 2u) terminateRayEXT;
})",
                      "rahit");
}

}  // namespace

// vec3, the hit attribute the Vulkan CTS and most samples declare (.xy are
// a triangle's barycentrics), and a lone float (its first barycentric,
// which ommx widens to a vec2): the prologue reads the barycentrics from
// them, so every ray agrees with the rules as with the vec2 any-hit; a
// wrong read would classify the wrong micro-triangle. The float any-hit
// also checks that the application still reads the first barycentric.
TEST_F(GpuPipeline, HitAttributeVec3AndScalar) {
  std::mt19937 rng(48);
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    micromaps.push_back(randomMicromap(rng, 5, format));
  const auto vec3 = anyHitDeclaring("hitAttributeEXT vec3 attribs;",
                                    "gl_HitKindEXT == 3u || (attribs.x >= 0.0 && attribs.y >= 0.0 "
                                    "&& attribs.x + attribs.y <= 1.0001)");
  const auto scalar = anyHitDeclaring("hitAttributeEXT float u;",
                                      "gl_HitKindEXT == 3u ? u == 0.25 : (u >= 0.0 && u <= 1.0)");
  for (auto [name, spirv] : {std::pair{"vec3", std::span<const uint32_t>(vec3)},
                             std::pair{"float", std::span<const uint32_t>(scalar)}}) {
    SCOPED_TRACE(name);
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u});
    run.anyHit = spirv;
    auto targets = flagMatrixTargets(micromaps, 16);
    for (auto& t : plainTargets()) targets.push_back(std::move(t));
    const auto r = runOmmPipeline(ctx(), lowering_, targets, run);
    expectAllMatch(r);
    EXPECT_GT(r.anyHitCalls, 0u);
  }
}

// A pipeline without the micromap flag reads no barycentrics, so an any-hit
// whose hit attribute cannot hold them (a float, then a vec3) is accepted,
// and every ray is classified by its geometry opacity flag.
TEST_F(GpuPipeline, WithoutMicromapsAnyHitAttributeIsNotRead) {
  std::mt19937 rng(49);
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    micromaps.push_back(randomMicromap(rng, 3, format));
  const auto custom =
      anyHitDeclaring("struct Hit { float t; vec3 normal; }; hitAttributeEXT Hit hit;");
  auto targets = flagMatrixTargets(micromaps, 16);
  for (auto& t : plainTargets()) targets.push_back(std::move(t));
  OmmPipelineRun run;
  run.rayFlags = rayFlagCombinations({0u, 0x4u});
  run.anyHit = custom;
  run.micromapsEnabled = false;
  const auto r = runOmmPipeline(ctx(), lowering_, targets, run);
  expectAllMatch(r, /*expectIgnored=*/false);
  EXPECT_GT(r.anyHitCalls, 0u);
}

// A procedural hit group with its own any-hit, reading the intersection
// shader's struct (which does not begin with two floats, so it could not
// hold barycentrics): accepted, and the values the intersection shader
// reported reach the any-hit intact (else it counts 1000 calls); the
// triangle group keeps the vec2 any-hit and micromaps classify as always.
TEST_F(GpuPipeline, ProceduralAnyHitReadsTheIntersectionShadersAttributes) {
  std::mt19937 rng(50);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 4, kFormat4State)};
  const std::string hit =
      "struct Hit { float t; vec3 normal; uint tag; }; hitAttributeEXT Hit hit;";
  const auto anyHit = anyHitDeclaring(
      hit, "hit.t == 0.25 && hit.normal == vec3(0.5, 0.75, 1.0) && hit.tag == 0xC0FFEEu");
  const auto intersection = compileStage(R"(#version 460
#extension GL_GOOGLE_include_directive : require
#include "omm_pipeline.glsl"
)" + hit + R"(
void main() {
  atomicAdd(records[ommRecord() + 4u], 1u);
  records[ommRecord() + 5u] = gl_IncomingRayFlagsEXT;
  hit = Hit(0.25, vec3(0.5, 0.75, 1.0), 0xC0FFEEu);
  reportIntersectionEXT(max(gl_RayTminEXT, 0.9), 3u);
})",
                                         "rint");
  auto targets = flagMatrixTargets(micromaps, 16);
  for (auto& t : plainTargets()) targets.push_back(std::move(t));
  for (uint32_t policy : {0u, 1u}) {
    SCOPED_TRACE(policy);
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u});
    run.anyHitPolicy = policy;
    run.proceduralAnyHit = anyHit;
    run.intersection = intersection;
    run.checkAabbAttributes = false;  // closest-hit reads them as a vec2
    const auto r = runOmmPipeline(ctx(), lowering_, targets, run);
    expectAllMatch(r, policy == 1u);
    EXPECT_GT(r.anyHitCalls, 0u);
    EXPECT_GT(r.intersectionCalls, 0u);
  }
}

// Hit groups without an any-hit shader get the supplied one: opaque-by-micromap
// and unknown candidates are committed, transparent ones ignored, culling obeys
// the flags the driver never saw.
TEST_F(GpuPipeline, HitGroupsWithoutAnyHit) {
  std::mt19937 rng(43);
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    for (uint32_t level : {0u, 2u, 5u}) micromaps.push_back(randomMicromap(rng, level, format));
  auto targets = flagMatrixTargets(micromaps, 16);
  for (auto& t : plainTargets()) targets.push_back(std::move(t));
  OmmPipelineRun run;
  run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
  run.applicationAnyHit = false;
  const auto r = runOmmPipeline(ctx(), lowering_, targets, run);
  expectAllMatch(r);
  EXPECT_EQ(r.suppliedAnyHits, 1u);
  EXPECT_EQ(r.anyHitCalls, 0u);
}

// AABBs with an intersection shader mixed with micromap triangles in one
// TLAS: the intersection shader runs unless CullOpaque/CullNoOpaque drop the
// box after the instance and ray overrides; any-hit only for non-opaque boxes.
TEST_F(GpuPipeline, AabbsWithIntersectionShaderMixedIn) {
  std::mt19937 rng(44);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 2, kFormat4State)};
  auto targets = flagMatrixTargets(micromaps, 16);
  for (auto& t : plainTargets()) targets.push_back(std::move(t));
  for (bool appAnyHit : {true, false}) {
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
    run.applicationAnyHit = appAnyHit;
    SCOPED_TRACE(appAnyHit ? "application any-hit" : "supplied any-hit");
    const auto r = runOmmPipeline(ctx(), lowering_, targets, run);
    expectAllMatch(r);
    EXPECT_GT(r.intersectionCalls, 0u);
  }
}

TEST_F(GpuPipeline, SpecialIndicesNullMicromapAndIndexTypes) {
  std::mt19937 rng(45);
  const Micromap m = randomMicromap(rng, 3, kFormat4State, 3);
  std::vector<IndexCase> cases;
  for (uint32_t type : {uint32_t(kIndexTypeUint16), uint32_t(kIndexTypeUint32)}) {
    const uint32_t all = type == kIndexTypeUint16 ? 0xFFFFu : 0xFFFFFFFFu;
    for (uint32_t s = 0; s < 4; ++s) {
      cases.push_back({type, all - s, false, 0});
      cases.push_back({type, all - s, true, 0});
    }
    cases.push_back({type, 1, false, 1});
  }
  const IndexCaseTargets indexed =
      indexCaseTargets(cases,
                       {0u, uint32_t(kInstanceForceOpacityMicromap2State),
                        uint32_t(kInstanceForceOpaque), uint32_t(kInstanceForceNoOpaque)},
                       m, 3);
  const std::vector<OmmTarget>& targets = indexed.targets;
  for (bool appAnyHit : {true, false}) {
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
    run.applicationAnyHit = appAnyHit;
    SCOPED_TRACE(appAnyHit ? "application any-hit" : "supplied any-hit");
    expectAllMatch(runOmmPipeline(ctx(), lowering_, targets, run));
  }
}

// Levels 9..12: 32768 micro-triangle centroids spread over each index range
// (every one at level 9 is 4^9 = 262144, too many rays for CI).
TEST_F(GpuPipeline, HighLevels) {
  std::mt19937 rng(46);
  for (uint32_t level = 9; level <= 12; ++level) {
    std::vector<Micromap> micromaps;
    for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
      micromaps.push_back(randomMicromap(rng, level, format));
    const std::vector<OmmTarget> targets = unindexedTargets(micromaps, level, 1u << 15);
    OmmPipelineRun run;
    run.rayFlags = {0u, 0x400u};
    SCOPED_TRACE("level " + std::to_string(level));
    expectMatchesRules(runOmmPipeline(ctx(), lowering_, targets, run),
                       {CandidateOutcome::kNonOpaque, CandidateOutcome::kOpaque});
  }
}

// glslang folds traceRayEXT(..., gl_RayFlagsOpaqueEXT |
// gl_RayFlagsForceOpacityMicromap2StateEXT, ...) into a constant.
TEST_F(GpuPipeline, ConstantFlagsWithForce2State) {
  std::mt19937 rng(47);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State),
                                     randomMicromap(rng, 3, kFormat2State)};
  OmmPipelineRun run;
  run.rayFlags = {0x401u};
  run.raygen = kOmmPipelineConstOpaque2StateSpv;
  expectMatchesRules(runOmmPipeline(ctx(), lowering_, flagMatrixTargets(micromaps, 16), run),
                     {CandidateOutcome::kIgnored, CandidateOutcome::kOpaque});
}

// A pipeline created without the micromap flag: micromap geometry falls back to
// its geometry opacity, as for a ray query whose OpacityMicromapIdKHR is false.
TEST_F(GpuPipeline, PipelineWithoutTheMicromapFlag) {
  std::mt19937 rng(48);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State)};
  OmmPipelineRun run;
  run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
  run.micromapsEnabled = false;
  expectAllMatch(runOmmPipeline(ctx(), lowering_, flagMatrixTargets(micromaps, 16), run),
                 /*expectIgnored=*/false);
}

// Recursion: closest-hit traces the same ray again with other flags (0x400
// among them); the second ray is classified under its own flags, and its
// closest-hit or miss reads them back.
TEST_F(GpuPipeline, TracesFromClosestHit) {
  std::mt19937 rng(49);
  std::vector<Micromap> micromaps;
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)})
    micromaps.push_back(randomMicromap(rng, 3, format));
  for (uint32_t second : {0x400u, 0x401u, 0x480u, 0x440u, 0x2u, 0x408u}) {
    OmmPipelineRun run;
    run.rayFlags = {0u, 0x2u, 0x4u};
    run.applicationAnyHit = false;
    run.secondRayFlags = second;
    SCOPED_TRACE("second ray flags " + std::to_string(second));
    expectNoMismatches(runOmmPipeline(ctx(), lowering_, flagMatrixTargets(micromaps, 16), run));
  }
}

// Pipeline libraries: the hit groups in a library lowered on its own (the
// supplied any-hit goes into it), linked by the pipeline holding raygen and
// miss, which passes the library's table binding to its own lowering.
TEST_F(GpuPipeline, PipelineLibraries) {
  std::mt19937 rng(50);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 2, kFormat4State),
                                     randomMicromap(rng, 4, kFormat2State)};
  auto targets = flagMatrixTargets(micromaps, 16);
  for (auto& t : plainTargets()) targets.push_back(std::move(t));
  for (bool appAnyHit : {true, false}) {
    OmmPipelineRun run;
    run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
    run.applicationAnyHit = appAnyHit;
    run.asLibraries = true;
    SCOPED_TRACE(appAnyHit ? "application any-hit" : "supplied any-hit");
    const auto r = runOmmPipeline(ctx(), lowering_, targets, run);
    expectAllMatch(r);
    EXPECT_EQ(r.suppliedAnyHits, appAnyHit ? 0u : 1u);
  }
}

// Partitioned geometry: fully opaque triangles are driver-opaque, so a
// pipeline without the micromap flag must have the driver return them
// (NoOpaque added, marked in the carrier) while every stage still reads the
// application's flags; with the flag, traversal commits them itself.
TEST_F(GpuPipeline, PartitionedGeometryWithAndWithoutMicromaps) {
  std::mt19937 rng(51);
  const Micromap m = randomMicromap(rng, 3, kFormat4State);
  std::vector<std::vector<uint8_t>> indexData;
  std::vector<OmmTarget> targets;
  for (uint32_t raw :
       {0xFFFEu, 0xFFFFu, 0xFFFCu, 0u})  // FULLY_OPAQUE, _TRANSPARENT, _UNKNOWN_OPAQUE, data
    for (bool opaque : {false, true})
      for (uint32_t inst : {0u, uint32_t(kInstanceForceNoOpaque), uint32_t(kInstanceForceOpaque)}) {
        indexData.emplace_back(4);
        std::memcpy(indexData.back().data(), &raw, 2);
        OmmTarget t;
        t.geometry.primitiveCount = 1;
        t.geometry.flags = opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
        t.geometry.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeUint16, nullptr, 2, 0, &m};
        t.instanceFlags = inst;
        t.points = microTriangleCentroids(3);
        targets.push_back(std::move(t));
      }
  for (size_t i = 0; i < targets.size(); ++i)
    targets[i].geometry.opacityMicromap->indexData = indexData[i].data();
  for (bool micromaps : {true, false})
    for (bool appAnyHit : {true, false}) {
      OmmPipelineRun run;
      run.rayFlags = rayFlagCombinations({0u, 0x4u, 0x8u});
      run.partition = true;
      run.micromapsEnabled = micromaps;
      run.applicationAnyHit = appAnyHit;
      SCOPED_TRACE(std::string(micromaps ? "micromaps" : "no micromaps") +
                   (appAnyHit ? ", application any-hit" : ", supplied any-hit"));
      expectAllMatch(runOmmPipeline(ctx(), lowering_, targets, run), micromaps);
    }
}
