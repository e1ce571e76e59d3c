// Layer mode on lavapipe: shaders lowered with a RegistryBackend as
// LoweringOptions::backend read a registry built by hand (tests/registry_harness.h),
// the oracle of the lookup before the layer builds registries itself. Every
// ray's outcome and custom index must be what the C++ rules say of the
// records, and what docs/lowering.md says where the records are undefined.
#include <cstring>
#include <fstream>
#include <iterator>
#include <random>

#include "flag_matrix.h"
#include "gpu_fixture.h"
#include "kOmmShapeOptimizedSpv.h"
#include "kOmmShapeSizeOptimizedSpv.h"
#include "kOmmShapeSpv.h"
#include "kOmmShapeStructuredOptimizedSpv.h"
#include "kRegistryShapeOptimizedSpv.h"
#include "kRegistryShapeSpirv10Spv.h"
#include "kRegistryShapeSpirv14Spv.h"
#include "omm_harness.h"
#include "ommx/glslc/glsl_frontend.h"
#include "ommx/micromap_layout.h"
#include "ommx/passes/lower_ray_queries.h"
#include "registry_harness.h"
#include "report_checks.h"
#include "test_inputs.h"
#include "test_shaders.h"

using namespace ommx;

namespace {
using namespace ommx::test;

// tests/shaders/registry_shape.comp through ommx::glslc.
std::vector<uint32_t> compileRegistryShape() { return compileShaderFile("registry_shape.comp"); }

// Lowers `module` in layer mode for whatever registry the harness built.
std::function<std::vector<uint32_t>(uint64_t)> layerLowering(
    std::span<const uint32_t> module, LoweringStats* stats = nullptr,
    MicromapSemantics semantics = MicromapSemantics::kAuto) {
  return [module, stats, semantics](uint64_t registry) {
    LoweringOptions o;
    o.backend = ommx::RegistryBackend{registry};
    o.semantics = semantics;
    auto r = lowerOpacityMicromaps(module, o);
    EXPECT_TRUE(r.ok()) << r.message();
    if (!r) return std::vector<uint32_t>{};
    if (stats) *stats = r->stats;
    return r->spirv;
  };
}

// Sample points: `limit` micro-triangle centroids at `level` of every
// primitive of every geometry of instance `instance`.
void addPoints(RegScene& scene, uint32_t instance, uint32_t level, uint32_t limit) {
  const RegBlas& blas = scene.blases[scene.instances[instance].blas];
  for (uint32_t g = 0; g < blas.geometries.size(); ++g)
    for (uint32_t p = 0; p < blas.geometries[g].primitiveCount; ++p)
      for (auto c : microTriangleCentroids(level, limit))
        scene.points.push_back({instance, g, p, c[0], c[1]});
}

uint32_t allOnes(uint32_t indexType) {
  return indexType == kIndexTypeUint8 ? 0xFFu : indexType == kIndexTypeUint16 ? 0xFFFFu : ~0u;
}

}  // namespace

class GpuLayerMode : public GpuTest {};

// Every instance flag combination on 2- and 4-state micromaps over opaque
// and non-opaque geometry; special indices of every index type, with and
// without a (null) micromap; baseTriangle; a BLAS of three geometries of
// several primitives; a BLAS without micromaps; each with every legal ray
// flag combination. Custom indices come back as the application's.
TEST_F(GpuLayerMode, RegistryLookupFollowsTheRules) {
  std::mt19937 rng(71);
  const Micromap m4 = randomMicromap(rng, 3, kFormat4State, 3);
  const Micromap m2 = randomMicromap(rng, 3, kFormat2State, 3);
  RegScene scene;
  uint32_t customIndex = 0x12345;
  auto addInstance = [&](uint32_t blas, uint32_t flags, uint32_t level, uint32_t limit) {
    scene.instances.push_back({blas, flags, customIndex, RegSlot::kPrepared});
    customIndex = (customIndex * 2654435761u + 17u) & 0xFFFFFFu;
    addPoints(scene, uint32_t(scene.instances.size() - 1), level, limit);
  };
  for (const Micromap* m : {&m4, &m2})
    for (bool opaque : {false, true}) {
      RegGeometry g;
      g.opaque = opaque;
      g.hasMicromap = true;
      g.micromap = m;
      g.baseTriangle = 1;  // index NONE: primitive 0 + 1
      scene.blases.push_back({{g}});
      for (uint32_t k = 0; k < 16; ++k)
        addInstance(uint32_t(scene.blases.size() - 1), instanceFlagCombination(k), 3, 16);
    }
  // Special indices and plain indices through every index type, the same
  // with a null micromap (where a plain index has nothing to name).
  for (uint32_t type :
       {uint32_t(kIndexTypeUint8), uint32_t(kIndexTypeUint16), uint32_t(kIndexTypeUint32)})
    for (bool null : {false, true}) {
      RegGeometry g;
      g.hasMicromap = true;
      g.indexType = type;
      g.indices = {allOnes(type), allOnes(type) - 1, allOnes(type) - 2, allOnes(type) - 3, 1, 0};
      g.primitiveCount = uint32_t(g.indices.size());
      g.baseTriangle = 1;
      g.micromap = null ? nullptr : &m4;
      scene.blases.push_back({{g}});
      for (uint32_t flags :
           {0u, uint32_t(kInstanceForceOpacityMicromap2State), uint32_t(kInstanceForceOpaque)})
        addInstance(uint32_t(scene.blases.size() - 1), flags, 2, 4);
    }
  {
    // Three geometries: plain opaque, a micromap through 16-bit indices, plain non-opaque.
    RegGeometry plainOpaque, indexed, plain;
    plainOpaque.opaque = true;
    plainOpaque.primitiveCount = 2;
    indexed.hasMicromap = true;
    indexed.indexType = kIndexTypeUint16;
    indexed.indices = {2, 0, 0xFFFE};
    indexed.primitiveCount = 3;
    indexed.micromap = &m2;
    plain.primitiveCount = 2;
    scene.blases.push_back({{plainOpaque, indexed, plain}});
    for (uint32_t k : {0u, 1u, 2u, 4u, 8u})
      addInstance(uint32_t(scene.blases.size() - 1), instanceFlagCombination(k), 3, 8);
  }
  {
    // No micromaps at all: the driver's view is exact, the custom index still the application's.
    RegGeometry plain;
    scene.blases.push_back({{plain}});
    for (uint32_t k : {0u, 1u, 2u})
      addInstance(uint32_t(scene.blases.size() - 1), instanceFlagCombination(k), 2, 4);
  }
  LoweringStats stats;
  const auto shader = compileRegistryShape();
  RegReport r =
      runRegistryScene(ctx(), scene, rayFlagCombinations(), layerLowering(shader, &stats));
  expectMatchesRules(r);
  EXPECT_GT(r.appCustomIndices, r.rays / 4);
  EXPECT_TRUE(std::holds_alternative<ommx::RegistryBackend>(stats.backend));
  EXPECT_EQ(stats.customIndexSites, 2u);  // candidate and committed
  EXPECT_EQ(stats.fusedProceedSites, 1u);
}

// Registry contents the layer never writes must neither crash nor lose the
// device, and come out as docs/lowering.md says: an instance the registry
// does not find keeps the driver's view and custom index; a geometry it
// cannot reach the driver's view with the application's custom index; a
// triangle whose micromap cannot be read the geometry's own opacity.
TEST_F(GpuLayerMode, CorruptRegistryDataComesOutAsDocumented) {
  std::mt19937 rng(72);
  const Micromap m = randomMicromap(rng, 3, kFormat4State, 2);
  RegGeometry good;
  good.hasMicromap = true;
  good.micromap = &m;
  RegScene scene;
  auto withGeometry = [&](RegGeometry g, bool nullEntry = false,
                          std::optional<uint32_t> geometryCount = std::nullopt) {
    RegBlas b{{g}, geometryCount, nullEntry};
    scene.blases.push_back(b);
    return uint32_t(scene.blases.size() - 1);
  };
  std::vector<uint32_t> blases;
  blases.push_back(withGeometry(good));             // 0: for the slot cases
  blases.push_back(withGeometry(good, true));       // the instance has no BLAS entry
  blases.push_back(withGeometry(good, false, 0u));  // geometry past the record count
  RegGeometry g = good;
  g.recordPrimitiveCount = 0;  // primitive past the record's count
  blases.push_back(withGeometry(g));
  g = good;
  g.indexType = kIndexTypeUint32;
  g.indices = {100};  // index past the micromap's triangles
  blases.push_back(withGeometry(g));
  g.indices = {3};
  g.baseTriangle = 0xFFFFFFFEu;  // index + baseTriangle wraps to triangle 1, which exists
  blases.push_back(withGeometry(g));
  g = good;
  g.indexType = kIndexTypeUint16;
  g.indices = {0};
  g.nullIndexCopy = true;  // an index type without an index copy
  blases.push_back(withGeometry(g));
  g = good;
  g.corruptImage = [](std::vector<uint8_t>& image) { image[OMMX_MM_W_FLAGS * 4] |= 1; };
  blases.push_back(withGeometry(g));  // an INVALID image
  g.corruptImage = [](std::vector<uint8_t>& image) { image[OMMX_MM_W_MAGIC * 4] ^= 0xFF; };
  blases.push_back(withGeometry(g));  // not an image
  g.corruptImage = [](std::vector<uint8_t>& image) {
    uint32_t records;
    std::memcpy(&records, &image[OMMX_MM_W_RECORDS_OFFSET * 4], 4);
    const size_t at = records + OMMX_MM_R_LEVEL_FORMAT * 4;  // triangle 0
    const uint32_t level = 3;                                // format NONE
    std::memcpy(&image[at], &level, 4);
  };
  blases.push_back(withGeometry(g));
  const RegSlot slots[] = {RegSlot::kZero, RegSlot::kPastCapacity, RegSlot::kPastCount};
  uint32_t customIndex = 0x1000;
  for (uint32_t flags : {0u, uint32_t(kInstanceForceOpaque), uint32_t(kInstanceForceNoOpaque)}) {
    for (RegSlot slot : slots) scene.instances.push_back({blases[0], flags, customIndex++, slot});
    for (size_t b = 1; b < blases.size(); ++b)
      scene.instances.push_back({blases[b], flags, customIndex++, RegSlot::kPrepared});
    scene.instances.push_back({blases[0], flags, customIndex++, RegSlot::kPrepared});  // intact
  }
  for (uint32_t i = 0; i < scene.instances.size(); ++i) addPoints(scene, i, 3, 64);
  const auto shader = compileRegistryShape();
  RegReport r = runRegistryScene(ctx(), scene, rayFlagCombinations(), layerLowering(shader));
  expectMatchesRules(r);
  // Once more after the corrupt reads: the device is still usable.
  RegScene intact;
  intact.blases = {scene.blases[0]};
  intact.instances = {{0, 0, 7, RegSlot::kPrepared}};
  addPoints(intact, 0, 3, 64);
  RegReport again = runRegistryScene(ctx(), intact, {0u}, layerLowering(shader));
  ASSERT_TRUE(again.error.empty()) << again.error;
  EXPECT_EQ(again.mismatches, 0u);
}

// KHR semantics with micromaps off: micromap geometry (built non-opaque by
// the layer) falls back to its geometry opacity from the record.
TEST_F(GpuLayerMode, MicromapsOffFallBackToTheGeometryRecord) {
  std::mt19937 rng(73);
  std::vector<Micromap> micromaps;
  micromaps.push_back(randomMicromap(rng, 3, kFormat4State, 1));
  const RegScene scene = flagMatrixScene(micromaps, 3, 4, 1);
  const auto shader = compileRegistryShape();
  // KHR semantics without OpacityMicromapIdKHR: micromaps off.
  RegReport r = runRegistryScene(ctx(), scene, rayFlagCombinations(),
                                 layerLowering(shader, nullptr, MicromapSemantics::kKhr), 2, false);
  expectMatchesRules(r);
}

// What applications ship, in layer mode: the shapes after spirv-opt -O /
// -Os, whose loop bodies are folded into the continue block. The proceed
// must still be filtered in the application's own loop (the fast form), and
// every ray conform.
TEST_F(GpuLayerMode, OptimizedModulesKeepTheFastFormAndConform) {
  std::mt19937 rng(74);
  std::vector<Micromap> micromaps;
  micromaps.push_back(randomMicromap(rng, 3, kFormat4State, 1));
  micromaps.push_back(randomMicromap(rng, 2, kFormat2State, 1));
  const RegScene scene = flagMatrixScene(micromaps, 3, 8, 100);
  struct Module {
    std::span<const uint32_t> spirv;
    uint32_t wordsPerRay;
  } modules[] = {{kOmmShapeOptimizedSpv, 1},
                 {kOmmShapeSizeOptimizedSpv, 1},
                 {kOmmShapeStructuredOptimizedSpv, 1},
                 {kRegistryShapeOptimizedSpv, 2}};
  for (const Module& module : modules) {
    LoweringStats stats;
    RegReport r = runRegistryScene(ctx(), scene, rayFlagCombinations(),
                                   layerLowering(module.spirv, &stats), module.wordsPerRay);
    EXPECT_EQ(stats.fusedProceedSites, 1u) << "the nested fallback was used";
    expectMatchesRules(r);
  }
}

// omm_shape.comp as compiled, unoptimized, in layer mode, against table mode
// on the same targets (every instance flag combination over opaque and
// non-opaque geometry, 2- and 4-state micromaps): both conform, ray for ray
// as many. (What layer mode costs against table mode on these targets at
// level 5: ommx-bench-layer-mode.)
TEST_F(GpuLayerMode, UnoptimizedShapeConformsAsTableModeDoes) {
  std::mt19937 rng(75);
  std::vector<Micromap> micromaps;
  micromaps.push_back(randomMicromap(rng, 3, kFormat4State, 1));
  micromaps.push_back(randomMicromap(rng, 3, kFormat2State, 1));
  const std::vector<OmmTarget> targets = flagMatrixTargets(micromaps);
  const RegScene scene = flagMatrixScene(micromaps, 3);
  LoweringOptions tableOptions;
  tableOptions.backend = ommx::TableBackend{1, 0};
  auto tableShader = lowerOpacityMicromaps(kOmmShapeSpv, tableOptions);
  ASSERT_TRUE(tableShader.ok()) << tableShader.message();
  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  OmmReport table = runOmmShape(ctx(), tableShader->spirv, targets, run);
  ASSERT_TRUE(table.error.empty()) << table.error;
  EXPECT_EQ(table.mismatches, 0u);
  RegReport layer = runRegistryScene(ctx(), scene, run.rayFlags, layerLowering(kOmmShapeSpv), 1);
  expectMatchesRules(layer);
  EXPECT_EQ(layer.rays, table.rays);
}

// Modules older than SPIR-V 1.5 (Vulkan 1.1 applications with
// VK_KHR_spirv_1_4 ship 1.4), where device addresses are an extension: the
// lowering declares SPV_KHR_physical_storage_buffer, the output validates in
// both envs and traces as the 1.5 module does.
TEST_F(GpuLayerMode, SpirvBefore1_5GetsTheExtensionAndConforms) {
  std::mt19937 rng(76);
  const Micromap m = randomMicromap(rng, 3, kFormat4State, 2);
  RegScene scene;
  RegGeometry g;
  g.hasMicromap = true;
  g.indexType = kIndexTypeUint8;
  g.indices = {1, 0xFE, 0};
  g.primitiveCount = 3;
  g.micromap = &m;
  scene.blases.push_back({{g}});
  for (uint32_t k = 0; k < 16; ++k) {
    scene.instances.push_back({0, instanceFlagCombination(k), 40 + k, RegSlot::kPrepared});
    addPoints(scene, k, 3, 16);
  }
  const std::span<const uint32_t> modules[] = {kRegistryShapeSpirv14Spv, kRegistryShapeSpirv10Spv};
  for (std::span<const uint32_t> module : modules) {
    SCOPED_TRACE(module[1] == 0x00010400u ? "SPIR-V 1.4" : "SPIR-V 1.0");
    ASSERT_LT(module[1], 0x00010500u);
    for (TargetEnv env : {TargetEnv::kVulkan1_2, TargetEnv::kVulkan1_3}) {
      LoweringOptions o;
      o.backend = ommx::RegistryBackend{0x100000};
      o.validation.targetEnv = env;
      auto r = lowerOpacityMicromaps(module, o);  // validates
      ASSERT_TRUE(r.ok()) << r.message();
      const auto& w = r->spirv;
      bool extension = false;
      for (size_t at = 5; at < w.size(); at += w[at] >> 16)
        if ((w[at] & 0xFFFF) == 10 /*OpExtension*/ &&
            std::string(reinterpret_cast<const char*>(&w[at + 1])) ==
                "SPV_KHR_physical_storage_buffer")
          extension = true;
      EXPECT_TRUE(extension);
      EXPECT_EQ(w[1], module[1]) << "the SPIR-V version changed";
    }
    expectMatchesRules(
        runRegistryScene(ctx(), scene, rayFlagCombinations(), layerLowering(module)));
  }
}
