// What reaching the records through device addresses costs: the same
// targets (every instance flag combination over opaque and non-opaque
// geometry, 2- and 4-state micromaps at level 5, every micro-triangle's
// centroid, every legal ray flag combination) traced by
// tests/shaders/omm_shape.comp lowered in table mode (the table buffer,
// ommx::runtime) and in layer mode (the registry read through device
// addresses, built by hand as tests/registry_harness.h builds it). Each
// round runs both modes, table then layer, and takes the fastest of
// `dispatches` dispatches of each (the pipeline is created once per mode and
// round, so that the comparison is on traversal alone); every ray of both
// must agree with the C++ rules, or the run fails. Validation layer off.
//
// Usage: ommx-bench-layer-mode [rounds (default 3)] [dispatches per mode (default 3)]
// `cmake --build build --target bench-layer-mode` runs it on lavapipe.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "flag_matrix.h"
#include "kBenchOmmShapeSpv.h"
#include "omm_harness.h"
#include "ommx/passes/lower_ray_queries.h"
#include "registry_harness.h"
#include "test_inputs.h"

using namespace ommx;
using namespace ommx::test;

int main(int argc, char** argv) {
  const int rounds = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  const uint32_t dispatches = argc > 2 ? uint32_t(std::max(1, std::atoi(argv[2]))) : 3;
  auto created = vk::Context::create({.requireLavapipe = true, .validation = false});
  if (!created) {
    std::fprintf(stderr, "ommx-bench-layer-mode: no lavapipe device with ray queries: %s\n",
                 created.message().c_str());
    return 1;
  }
  vk::Context& ctx = **created;

  std::mt19937 rng(75);
  std::vector<Micromap> micromaps;
  micromaps.push_back(randomMicromap(rng, 5, kFormat4State, 1));
  micromaps.push_back(randomMicromap(rng, 5, kFormat2State, 1));
  const std::vector<OmmTarget> targets = flagMatrixTargets(micromaps);
  const RegScene scene = flagMatrixScene(micromaps, 5);

  LoweringOptions tableOptions;
  tableOptions.backend = ommx::TableBackend{1, 0};
  auto tableShader = lowerOpacityMicromaps(kBenchOmmShapeSpv, tableOptions);
  if (!tableShader) {
    std::fprintf(stderr, "table mode lowering: %s\n", tableShader.message().c_str());
    return 1;
  }
  auto layerLowering = [](uint64_t registry) {
    LoweringOptions o;
    o.backend = ommx::RegistryBackend{registry};
    auto r = lowerOpacityMicromaps(kBenchOmmShapeSpv, o);
    if (!r) std::fprintf(stderr, "layer mode lowering: %s\n", r.message().c_str());
    return r ? r->spirv : std::vector<uint32_t>{};
  };

  OmmRun run;
  run.rayFlags = rayFlagCombinations();
  run.timedDispatches = dispatches;
  std::vector<double> ratios;
  for (int round = 0; round < rounds; ++round) {
    const OmmReport table = runOmmShape(ctx, tableShader->spirv, targets, run);
    if (!table.error.empty() || table.mismatches != 0) {
      std::fprintf(stderr, "table mode: %s %llu mismatches\n", table.error.c_str(),
                   static_cast<unsigned long long>(table.mismatches));
      return 1;
    }
    const RegReport layer =
        runRegistryScene(ctx, scene, run.rayFlags, layerLowering, 1, true, run.timedDispatches);
    if (!layer.error.empty() || layer.mismatches != 0 || layer.rays != table.rays) {
      std::fprintf(stderr, "layer mode: %s %llu mismatches of %llu rays\n", layer.error.c_str(),
                   static_cast<unsigned long long>(layer.mismatches),
                   static_cast<unsigned long long>(layer.rays));
      for (const auto& m : layer.firstMismatches) std::fprintf(stderr, "  %s\n", m.c_str());
      return 1;
    }
    ratios.push_back(layer.dispatchMs / table.dispatchMs);
    std::printf("%llu rays: table mode %.1f ms, layer mode %.1f ms (layer/table %.2fx)\n",
                static_cast<unsigned long long>(layer.rays), table.dispatchMs, layer.dispatchMs,
                ratios.back());
  }
  std::sort(ratios.begin(), ratios.end());
  std::printf(
      "(%d rounds, table then layer in each, fastest of %u dispatches per mode; median "
      "layer/table %.2fx)\n",
      rounds, dispatches, ratios[ratios.size() / 2]);
  return 0;
}
