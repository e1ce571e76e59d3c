// The lowering pass end to end on lavapipe: shaders written against
// GL_EXT_opacity_micromap, compiled by glslang 12, lowered by ommx, traced
// through micromap scenes; every ray's outcome must equal the C++ rules.
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <random>

#include "flag_matrix.h"
#include "gpu_fixture.h"
#include "kHandLookupSpv.h"
#include "kOmmShapeConst2StateCullNoOpaqueSpv.h"
#include "kOmmShapeConstOpaque2StateSpv.h"
#include "kOmmShapeFunctionStorageSpv.h"
#include "kOmmShapeHeaderConditionSpv.h"
#include "kOmmShapeOptimizedSpv.h"
#include "kOmmShapeSizeOptimizedSpv.h"
#include "kOmmShapeSpv.h"
#include "kOmmShapeStructuredOptimizedSpv.h"
#include "kOmmShapeStructuredSpv.h"
#include "kOmmShapeWrapperFunctionSpv.h"
#include "omm_harness.h"
#include "ommx/glslc/glsl_frontend.h"
#include "ommx/passes/lower_ray_queries.h"
#include "report_checks.h"
#include "test_inputs.h"
#include "test_shaders.h"

using namespace ommx;

namespace {
using namespace ommx::test;

std::vector<uint32_t> lower(std::span<const uint32_t> spirv,
                            MicromapSemantics semantics = MicromapSemantics::kAuto) {
  LoweringOptions o;
  o.semantics = semantics;
  o.backend = ommx::TableBackend{1, 0};
  auto r = lowerOpacityMicromaps(spirv, o);
  EXPECT_TRUE(r.ok()) << r.message();
  return r.ok() ? r->spirv : std::vector<uint32_t>{};
}

}  // namespace

class GpuLowering : public GpuTest {};

TEST_F(GpuLowering, EveryFlagCombinationAtLevels0To8) {
  std::mt19937 rng(11);
  const std::vector<Micromap> micromaps = randomMicromapsAtLevels(rng, 0, 8);
  const auto shader = lower(kOmmShapeSpv);
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  expectMatchesRules(runOmmShape(ctx(), shader, flagMatrixTargets(micromaps, 16), run));
}

TEST_F(GpuLowering, StructuredProgramBehavesLikeTheSimpleShape) {
  std::mt19937 rng(12);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State),
                                     randomMicromap(rng, 2, kFormat2State)};
  const auto shader = lower(kOmmShapeStructuredSpv);
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  expectMatchesRules(runOmmShape(ctx(), shader, flagMatrixTargets(micromaps, 64), run));
}

TEST_F(GpuLowering, ConstantFlagsFoldedByGlslang) {
  std::mt19937 rng(13);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 4, kFormat4State),
                                     randomMicromap(rng, 3, kFormat2State)};
  const auto targets = flagMatrixTargets(micromaps, 64);
  OmmRun run;
  run.rayFlags = {0x401};  // gl_RayFlagsOpaqueEXT | gl_RayFlagsForceOpacityMicromap2StateEXT
  OmmReport a = runOmmShape(ctx(), lower(kOmmShapeConstOpaque2StateSpv), targets, run);
  expectMatchesRules(a, {2u});
  run.rayFlags = {0x480};  // gl_RayFlagsCullNoOpaqueEXT | gl_RayFlagsForceOpacityMicromap2StateEXT
  OmmReport b = runOmmShape(ctx(), lower(kOmmShapeConst2StateCullNoOpaqueSpv), targets, run);
  expectMatchesRules(b, {0u});
}

// Special indices through every index type, a null micromap, baseTriangle 1,
// and plain geometry beside micromap geometry.
TEST_F(GpuLowering, SpecialIndicesIndexTypesAndBaseTriangle) {
  std::mt19937 rng(14);
  const Micromap m = randomMicromap(rng, 3, kFormat4State, 3);
  std::vector<IndexCase> cases;
  for (uint32_t type :
       {uint32_t(kIndexTypeUint8), uint32_t(kIndexTypeUint16), uint32_t(kIndexTypeUint32)}) {
    const uint32_t all = type == kIndexTypeUint8    ? 0xFFu
                         : type == kIndexTypeUint16 ? 0xFFFFu
                                                    : 0xFFFFFFFFu;
    for (uint32_t s = 0; s < 4; ++s) {
      cases.push_back({type, all - s, false, 0});
      cases.push_back({type, all - s, true, 0});
    }
    cases.push_back({type, 1, false, 1});  // micromap triangle 2
    cases.push_back({type, 0, false, 0});
  }
  cases.push_back({kIndexTypeNone, 0, false, 2});  // NONE: index = primitive 0, + base 2
  IndexCaseTargets indexed = indexCaseTargets(
      cases, {0u, uint32_t(kInstanceForceOpacityMicromap2State), uint32_t(kInstanceForceOpaque)}, m,
      3);
  std::vector<OmmTarget>& targets = indexed.targets;
  for (bool opaque : {false, true}) {  // plain geometry, no micromap
    OmmTarget t;
    t.geometry.primitiveCount = 1;
    t.geometry.flags = opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
    t.points = microTriangleCentroids(2);
    targets.push_back(std::move(t));
  }
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  expectMatchesRules(runOmmShape(ctx(), lower(kOmmShapeSpv), targets, run));
}

namespace {

// Compiles a KHR-mode test shader with the ommx GLSL front door and lowers it.
std::vector<uint32_t> compileAndLower(const std::string& file, LoweringStats* stats = nullptr) {
  const std::vector<uint32_t> compiled = compileShaderFile(file);
  if (compiled.empty()) return {};
  LoweringOptions o;
  o.backend = ommx::TableBackend{1, 0};
  auto lowered = lowerOpacityMicromaps(compiled, o);
  EXPECT_TRUE(lowered.ok()) << lowered.message();
  if (!lowered) return {};
  EXPECT_EQ(lowered->stats.semantics, MicromapSemantics::kKhr);
  if (stats) *stats = lowered->stats;
  return lowered->spirv;
}

std::vector<OmmTarget> khrTargets(const std::vector<Micromap>& micromaps) {
  return flagMatrixTargets(micromaps, 16);
}

}  // namespace

// KHR semantics: micromaps apply only where OpacityMicromapIdKHR resolves
// true. The spec constant keeps its SpecId through the lowering, so the
// application still switches micromaps at pipeline creation; false falls back
// to the geometry's opacity flags.
TEST_F(GpuLowering, KhrSpecConstantSwitchesMicromapsAtPipelineCreation) {
  std::mt19937 rng(21);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State),
                                     randomMicromap(rng, 2, kFormat2State)};
  const auto shader = compileAndLower("omm_shape_khr_spec.comp");
  OmmRun on;
  on.rayFlags = rayFlagCombinations();
  on.specialization = {{7, 1}};
  on.micromapsEnabled = true;
  expectMatchesRules(runOmmShape(ctx(), shader, khrTargets(micromaps), on));
  OmmRun off = on;
  off.specialization = {{7, 0}};
  off.micromapsEnabled = false;
  expectMatchesRules(runOmmShape(ctx(), shader, khrTargets(micromaps), off));
  OmmRun unspecialized = off;  // the spec constant's default is false
  unspecialized.specialization.clear();
  expectMatchesRules(runOmmShape(ctx(), shader, khrTargets(micromaps), unspecialized));
}

TEST_F(GpuLowering, KhrConstantTrueAndFalse) {
  std::mt19937 rng(22);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State)};
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  run.micromapsEnabled = true;
  expectMatchesRules(
      runOmmShape(ctx(), compileAndLower("omm_shape_khr_true.comp"), khrTargets(micromaps), run));
  run.micromapsEnabled = false;
  expectMatchesRules(
      runOmmShape(ctx(), compileAndLower("omm_shape_khr_false.comp"), khrTargets(micromaps), run));
}

TEST_F(GpuLowering, ForcedKhrModeWithoutExecutionModeDisablesMicromaps) {
  std::mt19937 rng(23);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 2, kFormat4State)};
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  run.micromapsEnabled = false;
  expectMatchesRules(
      runOmmShape(ctx(), lower(kOmmShapeSpv, MicromapSemantics::kKhr), khrTargets(micromaps), run));
}

// Levels 9..12 (the conformance suite probes up to 15): every micro-triangle
// at 9 and 10, an even spread of 2^16 at 11 and 12, 2- and 4-state, lossy
// builds among them (the emulation substitutes nothing, which the spec
// allows, so the exact answer is expected).
TEST_F(GpuLowering, HighLevelsEveryMicroTriangle) {
  std::mt19937 rng(31);
  const auto shader = lower(kOmmShapeSpv);
  for (uint32_t level = 9; level <= 12; ++level) {
    std::vector<Micromap> micromaps;
    for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)}) {
      const uint64_t bytes = triangleDataSize(level, format);
      std::vector<uint8_t> data(bytes);
      for (auto& b : data) b = uint8_t(rng());
      const MicromapTriangleKHR tri{0, uint16_t(level), uint16_t(format)};
      const MicromapUsageKHR usage{1, level, format};
      auto m = Micromap::build({std::span(&usage, 1), &tri, 8, data, level % 2 == 0});
      ASSERT_TRUE(m.ok()) << m.message();
      micromaps.push_back(std::move(*m));
    }
    const std::vector<OmmTarget> targets =
        unindexedTargets(micromaps, level, level <= 10 ? ~0u : 1u << 16);
    OmmRun run;
    run.rayFlags = {0u};
    SCOPED_TRACE("level " + std::to_string(level));
    expectMatchesRules(runOmmShape(ctx(), shader, targets, run));
  }
}

// The include's table lookup used by hand, without the pass: the state it
// reports for each candidate is the micromap's state at the hit.
TEST_F(GpuLowering, HandWrittenShaderReadsCandidateStates) {
  std::mt19937 rng(41);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 4, kFormat4State),
                                     randomMicromap(rng, 3, kFormat2State)};
  std::vector<OmmTarget> targets;
  for (const Micromap& m : micromaps) {
    OmmTarget t;
    t.geometry.primitiveCount = 1;
    t.geometry.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeNone, nullptr, 0, 0, &m};
    t.points = microTriangleCentroids(m.triangles()[0].subdivisionLevel);
    targets.push_back(std::move(t));
  }
  OmmTarget plain;  // no micromap: the lookup says so
  plain.geometry.primitiveCount = 1;
  plain.points = microTriangleCentroids(1);
  targets.push_back(plain);
  OmmRun run;
  run.rayFlags = {0};
  std::vector<uint32_t> expected;
  for (const auto& t : targets)
    for (const auto& p : t.points)
      expected.push_back(
          t.geometry.opacityMicromap
              ? 1u + uint32_t(t.geometry.opacityMicromap->micromap->stateAt(0, p[0], p[1]))
              : 0u);
  std::vector<uint32_t> got;
  OmmReport r = runOmmShape(ctx(), std::span<const uint32_t>(kHandLookupSpv), targets, run, &got);
  ASSERT_TRUE(r.error.empty()) << r.error;
  ASSERT_EQ(got.size(), expected.size());
  uint32_t states[5] = {};
  for (size_t i = 0; i < got.size(); ++i) {
    ASSERT_EQ(got[i], expected[i]) << "ray " << i;
    ++states[std::min(got[i], 4u)];
  }
  for (uint32_t s = 0; s < 5; ++s) EXPECT_GT(states[s], 0u) << "state " << s;
}

// The same shape in hand-written SPIR-V: the ray query in the Function
// storage class (as DXC emits it), signed-int ray flags, an OpPhi loop.
TEST_F(GpuLowering, FunctionStorageRayQueryAndSignedFlags) {
  std::mt19937 rng(51);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State),
                                     randomMicromap(rng, 2, kFormat2State)};
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  expectMatchesRules(runOmmShape(ctx(), lower(kOmmShapeFunctionStorageSpv),
                                 flagMatrixTargets(micromaps, 16), run));
  // The proceed in the loop header itself, with OpPhis on both sides.
  expectMatchesRules(runOmmShape(ctx(), lower(kOmmShapeHeaderConditionSpv),
                                 flagMatrixTargets(micromaps, 16), run));
}

// The ray query handed to a function by pointer (its loop proceeds there)
// and by value (stored into the function's own ray-query variable, whose
// ray flags it reads), as hand-written SPIR-V can and the Vulkan CTS does:
// every ray conforms, and the copy reports the flags the query was
// initialized with (0x100 in the result otherwise).
TEST_F(GpuLowering, RayQueryHandedToAWrapperFunction) {
  std::mt19937 rng(53);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State),
                                     randomMicromap(rng, 2, kFormat2State)};
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  expectMatchesRules(runOmmShape(ctx(), lower(kOmmShapeWrapperFunctionSpv),
                                 flagMatrixTargets(micromaps, 16), run));
}

// What applications ship: the same shapes after spirv-opt -O / -Os, which
// fold the loop body into its continue block. The proceed must still be
// fused with the application's loop (the fast form), and every ray conform.
TEST_F(GpuLowering, OptimizedModulesKeepTheFastFormAndConform) {
  std::mt19937 rng(61);
  std::vector<Micromap> micromaps = {randomMicromap(rng, 3, kFormat4State),
                                     randomMicromap(rng, 2, kFormat2State)};
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  const std::span<const uint32_t> modules[] = {kOmmShapeOptimizedSpv, kOmmShapeSizeOptimizedSpv,
                                               kOmmShapeStructuredOptimizedSpv};
  for (std::span<const uint32_t> module : modules) {
    LoweringOptions o;
    o.backend = ommx::TableBackend{1, 0};
    auto lowered = lowerOpacityMicromaps(module, o);
    ASSERT_TRUE(lowered.ok()) << lowered.message();
    EXPECT_EQ(lowered->stats.fusedProceedSites, 1u) << "the nested fallback was used";
    expectMatchesRules(runOmmShape(ctx(), lowered->spirv, flagMatrixTargets(micromaps, 16), run));
  }
}
