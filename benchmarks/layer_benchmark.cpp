// ommx-bench-layer: what VK_LAYER_OMMX_opacity_micromap costs, measured side
// by side in one run (never as timed tests):
//   1. the same frame (benchmarks/layer_frame_scene.h) through the layer and
//      through the library API directly, once pipelines are built: the layer
//      should cost at most 5% per frame;
//   2. pipeline creation: the layer's lowering at vkCreateShaderModule /
//      vkCreateComputePipelines against the driver's own compile of the
//      library-lowered module;
//   3. a TLAS build through the layer (its instance preparation included)
//      against the driver's, by instance count.
// Both sides use the same rawvk plumbing on lavapipe; the layer side is an
// application of VK_EXT_opacity_micromap, the library side one rewritten for
// ommx (no layer loaded). Wall times of submissions, medians of interleaved
// repetitions.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "kBenchFoliageOptimizedSpv.h"
#include "kBenchFoliageSpv.h"
#include "kBenchTraceExtSpv.h"
#include "layer_frame_scene.h"
#include "library_frame.h"
#include "ommx/core/reference.h"
#include "ommx/passes/lower_ray_queries.h"
#include "ommx/trace/layer_trace.h"
#include "rawvk/acceleration.h"
#include "rawvk/compute.h"
#include "rawvk/device.h"

using namespace ommx;

namespace {

const char* kUsage = R"(Usage: ommx-bench-layer [--quick] [--repetitions N]

Measures the ommx layer against the library API and the driver on lavapipe (see the top of
benchmarks/layer_benchmark.cpp). A part that cannot run says why. Exit status 1 when a part
could not run or the two paths' answers differ.
  --quick          a small frame and few instance counts (a check that the harness runs)
  --repetitions N  timed repetitions of each measurement (default 7; --quick 2)
)";

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

double seconds(const std::function<void()>& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Rays whose committed hit or candidate count differ between the two paths.
size_t differences(const std::vector<RayTrace>& a, const std::vector<RayTrace>& b) {
  if (a.size() != b.size()) return std::max(a.size(), b.size());
  size_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const TraceHit &x = a[i].committed, &y = b[i].committed;
    n += x.type != y.type || x.instance != y.instance || x.geometry != y.geometry ||
         x.primitive != y.primitive || x.t != y.t || x.u != y.u || x.v != y.v ||
         a[i].candidates.size() != b[i].candidates.size();
  }
  return n;
}

bool frame(rawvk::Device& plain, const bench::FrameConfig& fc, int reps) {
  const Scene scene = bench::cardField(fc);
  std::printf("\n1. frame: %u rays through %u cards in %u layers (4-state micromaps, level %u)\n",
              fc.width * fc.height, fc.cards, fc.layers, fc.level);
  bench::LibraryFrame library(plain, scene, kBenchTraceExtSpv);
  const std::vector<RayTrace> expected = library.trace();
  // The baseline itself against the CPU reference, on every 16th ray (the
  // reference's cost grows with rays times triangles).
  size_t wrong = 0, checked = 0;
  for (uint32_t i = 0; i < expected.size(); i += 16, ++checked)
    wrong += !checkRay(scene, i, expected[i]).empty();
  std::printf("library path: %zu of %zu checked rays agree with the CPU reference\n",
              checked - wrong, checked);
  if (wrong) return false;
  LayerTraceOptions lo;
  lo.validation = false;
  auto layer = LayerTrace::create(scene, kBenchTraceExtSpv, lo);
  if (!layer) {
    double t = 0;
    library.trace(&t);
    std::printf("library API: %.2f ms/frame\n", 1e3 * t);
    throw std::runtime_error(layer.message());
  }
  auto got = (*layer)->trace();
  if (!got) throw std::runtime_error(got.message());
  const size_t differ = differences(expected, *got);
  std::vector<double> lib, lay, ratio;
  for (int r = 0; r < reps; ++r) {
    double a = 0, b = 0;
    // Alternate which goes first: neither always runs on a warmer machine.
    if (r % 2) library.trace(&a);
    if (!(*layer)->trace()) throw std::runtime_error("layer trace failed");
    b = (*layer)->lastDispatchSeconds();
    if (!(r % 2)) library.trace(&a);
    lib.push_back(a), lay.push_back(b), ratio.push_back(b / a);
  }
  const double q = median(ratio);
  std::printf("%-22s %12s %12s %14s\n", "path", "ms/frame", "Mrays/s", "layer/library");
  const double rays = double(fc.width) * fc.height / 1e6;
  std::printf("%-22s %12.2f %12.2f %14s\n", "library API", 1e3 * median(lib), rays / median(lib),
              "1.000x");
  std::printf("%-22s %12.2f %12.2f %13.3fx  (%s the 5%% budget)\n", "VK_EXT through layer",
              1e3 * median(lay), rays / median(lay), q, q <= 1.05 ? "within" : "OVER");
  std::printf("answers: %s (committed hits and candidate counts, %zu rays)\n",
              differ ? (std::to_string(differ) + " rays DIFFER").c_str() : "identical",
              expected.size());
  return differ == 0;
}

struct Module {
  const char* name;
  std::span<const uint32_t> spirv;
  std::vector<rawvk::Binding> bindings;  // without the library's table buffer
  uint32_t push;
};

bool pipelines(rawvk::Device& plain, rawvk::Device& layered, int reps) {
  const VkDescriptorType kAs = VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR,
                         kBuf = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                         kTex = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
  const std::vector<rawvk::Binding> trace = {{0, kAs},  {1, kBuf}, {2, kBuf},
                                             {3, kBuf}, {4, kBuf}, {5, kBuf}};
  const std::vector<rawvk::Binding> foliage = {{0, kAs},  {1, kBuf}, {2, kBuf},
                                               {3, kBuf}, {4, kBuf}, {5, kTex}};
  const Module modules[] = {{"trace_ext.comp", kBenchTraceExtSpv, trace, 8},
                            {"foliage.comp", kBenchFoliageSpv, foliage, 96},
                            {"foliage.comp -O", kBenchFoliageOptimizedSpv, foliage, 96}};
  std::printf(
      "\n2. pipeline creation, ms (medians of %d): the layer's lowering (the pass in layer mode, "
      "in-process) and the driver's compile of its output (no layer), vs the whole "
      "vkCreateShaderModule + vkCreateComputePipelines through the layer\n",
      reps);
  std::printf("%-17s %12s %14s %14s %16s %14s\n", "module", "lowering", "driver compile",
              "through layer", "lowering/compile", "layer/driver");
  for (const Module& m : modules) {
    LoweringOptions lo;
    // Any 8-aligned address: the module is compiled, not run.
    lo.backend = ommx::RegistryBackend{0x10000};
    std::vector<double> pass, driver, layer;
    std::vector<uint32_t> lowered;
    for (int r = 0; r < reps; ++r) {
      pass.push_back(seconds([&] {
        auto l = lowerOpacityMicromaps(m.spirv, lo);
        if (!l) throw std::runtime_error(std::string(m.name) + ": " + l.message());
        lowered = l->spirv;
      }));
      auto create = [&](rawvk::Device& device, std::span<const uint32_t> spirv, const char* how) {
        try {
          rawvk::ComputeProgram p(device, spirv, m.bindings, m.push);
          return p.moduleSeconds + p.pipelineSeconds;
        } catch (const std::exception& e) {
          throw std::runtime_error(std::string(m.name) + ", " + how + ": " + e.what());
        }
      };
      driver.push_back(create(plain, lowered, "the driver given the layer-mode lowering"));
      layer.push_back(create(layered, m.spirv, "through the layer"));
    }
    std::printf("%-17s %12.2f %14.2f %14.2f %15.2fx %13.2fx\n", m.name, 1e3 * median(pass),
                1e3 * median(driver), 1e3 * median(layer), median(pass) / median(driver),
                median(layer) / median(driver));
  }
  return true;
}

// A BLAS of two card triangles, with a micromap when the device has the
// extension: what the TLAS instances point at.
uint32_t cardBlas(rawvk::Device& device, rawvk::SceneBuilder& builder, bool micromap) {
  rawvk::GeometryDesc g;
  g.vertices = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  if (micromap) {
    rawvk::MicromapDesc m;
    m.usage = {{2, 1, 2}};
    m.triangles = {{0, 1, 2}, {1, 1, 2}};
    m.data = {0xE4, 0x1B};
    builder.addMicromap(m);
    rawvk::MicromapBinding b;
    b.indexType = VK_INDEX_TYPE_UINT32;
    b.indices = {0, 0, 0, 0, 1, 0, 0, 0};
    b.indexStride = 4;
    b.micromap = 0;
    b.usage = {{2, 1, 2}};
    g.micromap = b;
  }
  const uint32_t blas = builder.addBlas(
      {g},
      VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR |
          (micromap ? VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT : 0));
  VkCommandBuffer cb = device.begin();
  builder.record(cb);
  device.submitAndWait(cb);
  return blas;
}

std::vector<VkAccelerationStructureInstanceKHR> instances(uint32_t n, VkDeviceAddress blas,
                                                          bool extensionFlags) {
  std::vector<VkAccelerationStructureInstanceKHR> v(n);
  for (uint32_t i = 0; i < n; ++i) {
    auto& inst = v[i];
    inst.transform.matrix[0][0] = inst.transform.matrix[1][1] = inst.transform.matrix[2][2] = 1;
    inst.transform.matrix[0][3] = float(i % 256) * 1.5f;
    inst.transform.matrix[1][3] = float(i / 256) * 1.5f;
    inst.instanceCustomIndex = i & 0xFFFFFF;
    inst.mask = 0xFF;
    // A mix of the extension's instance flags (what the layer must carry);
    // the driver side keeps only the core ones.
    const uint32_t flags[4] = {0, VK_GEOMETRY_INSTANCE_FORCE_OPACITY_MICROMAP_2_STATE_EXT,
                               VK_GEOMETRY_INSTANCE_DISABLE_OPACITY_MICROMAPS_EXT,
                               VK_GEOMETRY_INSTANCE_FORCE_OPAQUE_BIT_KHR};
    inst.flags = flags[i % 4] & (extensionFlags ? 0xFFu : 0x0Fu);
    inst.accelerationStructureReference = blas;
  }
  return v;
}

bool tlasBuilds(rawvk::Device& plain, rawvk::Device& layered, const std::vector<uint32_t>& counts,
                int reps) {
  rawvk::SceneBuilder plainBuilder(plain), layerBuilder(layered);
  const VkDeviceAddress plainBlas = plainBuilder.blasAddress(cardBlas(plain, plainBuilder, false));
  const VkDeviceAddress layerBlas = layerBuilder.blasAddress(cardBlas(layered, layerBuilder, true));
  std::printf("\n3. TLAS build (submission until idle), ms (medians of %d)\n", reps);
  std::printf("%10s %12s %12s %12s %14s %16s %18s\n", "instances", "driver", "layer",
              "layer/driver", "layer extra", "extra/instance", "record drv/layer");
  for (uint32_t n : counts) {
    rawvk::TopLevel a(plain, instances(n, plainBlas, false));
    rawvk::TopLevel b(layered, instances(n, layerBlas, true));
    std::vector<double> d, l, ratio;
    std::vector<double> recordDriver, recordLayer;
    auto build = [&](rawvk::Device& dev, rawvk::TopLevel& t) {
      VkCommandBuffer cb = dev.begin();
      // Recording is host work of the layer (its part of the build command).
      (&dev == &plain ? recordDriver : recordLayer).push_back(seconds([&] { t.record(cb); }));
      return seconds([&] { dev.submitAndWait(cb); });
    };
    build(plain, a), build(layered, b);  // first builds: allocations, pipelines
    for (int r = 0; r < reps; ++r) {
      double x, y;  // alternating which goes first
      if (r % 2) {
        x = build(plain, a);
        y = build(layered, b);
      } else {
        y = build(layered, b);
        x = build(plain, a);
      }
      d.push_back(x), l.push_back(y), ratio.push_back(y / x);
    }
    const double extra = median(l) - median(d);
    std::printf("%10u %12.3f %12.3f %11.2fx %14.3f %13.3f us %8.3f/%.3f ms\n", n, 1e3 * median(d),
                1e3 * median(l), median(ratio), 1e3 * extra, 1e6 * extra / n,
                1e3 * median(recordDriver), 1e3 * median(recordLayer));
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  int reps = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") {
      quick = true;
    } else if (a == "--repetitions" && i + 1 < argc) {
      char* end = nullptr;
      const long n = std::strtol(argv[++i], &end, 10);
      if (*end || n < 1 || n > 1000) {
        std::fprintf(stderr, "ommx-bench-layer: --repetitions: '%s' is not in 1..1000\n", argv[i]);
        return 1;
      }
      reps = int(n);
    } else if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else {
      std::fprintf(stderr, "ommx-bench-layer: unknown option '%s' (see --help)\n", a.c_str());
      return 1;
    }
  }
  if (reps == 0) reps = quick ? 2 : 7;
  bench::FrameConfig fc;
  if (quick) fc.width = fc.height = 64, fc.cards = 200;
  const std::vector<uint32_t> counts =
      quick ? std::vector<uint32_t>{16, 1024} : std::vector<uint32_t>{16, 256, 4096, 32768};

  bool ok = true;
  std::unique_ptr<rawvk::Device> plain, layered;
  try {
    rawvk::DeviceOptions o;
    o.ommxLayer = false;
    plain = std::make_unique<rawvk::Device>(o);
    std::printf("device: %s\n", plain->deviceName.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ommx-bench-layer: %s\n", e.what());
    return 1;
  }
  auto part = [&](const char* name, const std::function<bool()>& f) {
    try {
      ok &= f();
    } catch (const std::exception& e) {
      std::printf("\n%s: NOT MEASURED: %s\n", name, e.what());
      ok = false;
    }
  };
  part("1. frame", [&] { return frame(*plain, fc, reps); });
  part("layer device", [&] {
    layered = std::make_unique<rawvk::Device>(rawvk::DeviceOptions{});
    return true;
  });
  if (layered) {
    part("2. pipeline creation", [&] { return pipelines(*plain, *layered, quick ? 1 : 3); });
    part("3. TLAS builds", [&] { return tlasBuilds(*plain, *layered, counts, reps); });
  }
  return ok ? 0 : 1;
}
