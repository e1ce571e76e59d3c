// How long ommx takes to lower a large module, against spirv-opt -O (the
// SPIRV-Tools performance recipe, in process) on the same module, side by
// side in one run. The module is generated: many functions, each with its
// own ray query, micromap flags and proceed loop, compiled by glslang.
#include <benchmark/benchmark.h>
#include <spirv-tools/optimizer.hpp>

#include <cstdio>
#include <map>
#include <string>

#include "ommx/glslc/glsl_frontend.h"
#include "ommx/passes/lower_ray_queries.h"

namespace {

std::string generateShader(int functions) {
  std::string s =
      "#version 460\n#extension GL_EXT_ray_query : require\n#extension GL_EXT_opacity_micromap : "
      "require\n"
      "layout(local_size_x = 64) in;\n"
      "layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;\n"
      "layout(set = 0, binding = 1, std430) buffer Out { uint o[]; };\n"
      "layout(push_constant) uniform P { uint flags; } pc;\n";
  for (int k = 0; k < functions; ++k) {
    const std::string n = std::to_string(k);
    s +=
        "uint f" + n +
        "(vec3 origin, uint flags) {\n  rayQueryEXT q;\n"
        "  rayQueryInitializeEXT(q, scene, flags" +
        std::string(k % 2 ? " | gl_RayFlagsForceOpacityMicromap2StateEXT" : "") +
        ", 0xFF, origin + vec3(" + n +
        ".0), 0.0, vec3(0, 0, -1), 100.0);\n"
        "  uint c = 0u;\n  while (rayQueryProceedEXT(q)) {\n    c += " +
        n +
        "u;\n"
        "    if (rayQueryGetIntersectionTypeEXT(q, false) == "
        "gl_RayQueryCandidateIntersectionAABBEXT &&\n"
        "        rayQueryGetIntersectionCandidateAABBOpaqueEXT(q)) "
        "rayQueryGenerateIntersectionEXT(q, 1.0);\n"
        "    else if (c > 10u) rayQueryConfirmIntersectionEXT(q);\n  }\n"
        "  return c + rayQueryGetRayFlagsEXT(q) + uint(rayQueryGetIntersectionTEXT(q, true));\n}\n";
  }
  s += "void main() {\n  vec3 origin = vec3(gl_GlobalInvocationID);\n  uint sum = 0u;\n";
  for (int k = 0; k < functions; ++k)
    s += "  sum += f" + std::to_string(k) + "(origin, pc.flags);\n";
  s += "  o[gl_GlobalInvocationID.x] = sum;\n}\n";
  return s;
}

size_t instructionCount(const std::vector<uint32_t>& w) {
  size_t n = 0;
  for (size_t at = 5; at < w.size(); at += w[at] >> 16) ++n;
  return n;
}

const std::vector<uint32_t>& module() {
  static const std::vector<uint32_t> words = [] {
    ommx::GlslCompileOptions o;
    o.fileName = "generated.comp";
    auto r = ommx::compileGlsl(generateShader(650), o);
    if (!r) {
      std::fprintf(stderr, "%s\n", r.message().c_str());
      std::abort();
    }
    return r->spirv;
  }();
  return words;
}

// layer:1 lowers in layer mode (the registry backend), as the ommx layer
// does at vkCreateShaderModule.
void BM_OmmxLowering(benchmark::State& state) {
  const ommx::RayQueryLowering lowering;
  ommx::LoweringOptions options;
  options.validation.validate = state.range(0) != 0;
  if (state.range(1) != 0) options.backend = ommx::RegistryBackend{0x7f0000010000ull};
  for (auto _ : state) {
    auto r = lowering.run(module(), options);
    if (!r) state.SkipWithError(r.message().c_str());
    benchmark::DoNotOptimize(r);
  }
  state.counters["instructions"] = double(instructionCount(module()));
}
BENCHMARK(BM_OmmxLowering)
    ->ArgsProduct({{0, 1}, {0, 1}})
    ->ArgNames({"validate", "layer"})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

// spirv-opt -O, validating its input first as the command line does by
// default (validate:1), or not.
void BM_SpirvOptO(benchmark::State& state) {
  for (auto _ : state) {
    spvtools::Optimizer opt(SPV_ENV_VULKAN_1_2);
    opt.RegisterPerformancePasses();
    std::vector<uint32_t> out;
    spvtools::OptimizerOptions options;
    options.set_run_validator(state.range(0) != 0);
    if (!opt.Run(module().data(), module().size(), &out, options))
      state.SkipWithError("spirv-opt failed");
    benchmark::DoNotOptimize(out);
  }
}
BENCHMARK(BM_SpirvOptO)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("validate")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

// Collects the mean real times to print the ratios at the end.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) times[r.benchmark_name()] = r.GetAdjustedRealTime();
  }
  std::map<std::string, double> times;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  std::printf("generated module: %zu instructions, %zu words\n", instructionCount(module()),
              module().size());
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  auto timeOf = [&](const std::string& prefix) {
    for (const auto& [name, t] : reporter.times)
      if (name.rfind(prefix, 0) == 0) return t;
    return 0.0;
  };
  for (const char* v : {"validate:0", "validate:1"}) {
    const double ommx = timeOf(std::string("BM_OmmxLowering/") + v + "/layer:0");
    const double opt = timeOf(std::string("BM_SpirvOptO/") + v);
    if (ommx > 0 && opt > 0)
      std::printf("ommx lowering / spirv-opt -O (%s): %.3fx\n", v, ommx / opt);
  }
  benchmark::Shutdown();
}
