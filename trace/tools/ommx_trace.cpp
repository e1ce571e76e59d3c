// ommx-trace: runs a JSON scene on lavapipe through the emulation (or the CPU
// reference) and writes what every ray did; --check compares the two.
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

#include "ommx/core/reference.h"
#include "ommx/glslc/glsl_frontend.h"
#include "ommx/trace/device_scene.h"
#include "ommx/trace/layer_trace.h"
#include "ommx/trace/pipeline_trace.h"
#include "ommx/trace/scene_json.h"

namespace {

const char* kUsage =
    R"(Usage: ommx-trace SCENE.json [--layer] [--shader FILE.spv|FILE.comp] [--pipeline] [--reference]
                  [--check] [-o OUT.json]

Builds the scene on lavapipe through the ommx runtime, traces every ray with a compute
shader whose ray queries the ommx pass lowered, and writes one result per ray
(docs/scene-format.md).
  --layer       build and trace through VK_EXT_opacity_micromap as an application does,
                with the layer VK_LAYER_OMMX_opacity_micromap providing it (found in the
                build tree next to this program, or at the install location; an error,
                never the library path, when it is not loaded or does not expose the
                extension): vkCmdBuildMicromapsEXT, micromaps in the BLAS geometry, the
                instance flags, and the shader given to vkCreateShaderModule unlowered
  --shader F    use F (SPIR-V, or GLSL compiled with ommx-glslc) instead of the default
                shader; it must have the default shader's bindings (trace/shaders/trace_body.glsl)
  --pipeline    trace with a ray tracing pipeline lowered by ommx instead (any-hit
                invocations are the triangle candidates, intersection invocations
                the AABB candidates, closest-hit the committed hit; docs/ray-tracing.md);
                with --layer the pipeline's stages go to vkCreateRayTracingPipelinesKHR
                unlowered and the layer lowers them
  --reference   run the CPU reference instead of the device
  --check       run both; exit 1 on any disagreement, printing the ray, the scene
                elements involved and both answers
  -o F          write the results to F (default: standard output)
  --max-tests N refuse a scene whose rays times instanced primitives exceed N
                (default 2^30; 0: no limit)
)";

int fail(const std::string& m) {
  std::fprintf(stderr, "ommx-trace: %s\n", m.c_str());
  return 1;
}

bool readFile(const std::string& path, std::string& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scenePath, shaderPath, outPath;
  bool reference = false, check = false, layer = false, pipeline = false;
  ommx::SceneLimits limits;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--shader" && i + 1 < argc) {
      shaderPath = argv[++i];
    } else if (a == "-o" && i + 1 < argc) {
      outPath = argv[++i];
    } else if (a == "--max-tests") {
      // The whole value must be a non-negative integer: "-5", "1e3x" and
      // "1e999" are refused naming the option.
      const std::string v = i + 1 < argc ? argv[++i] : "";
      char* end = nullptr;
      errno = 0;
      const unsigned long long n = std::strtoull(v.c_str(), &end, 10);
      if (v.empty() || v[0] == '-' || *end || errno == ERANGE)
        return fail("--max-tests: '" + v + "' is not a non-negative integer");
      limits.maxRayPrimitiveTests = n;
    } else if (a == "--pipeline") {
      pipeline = true;
    } else if (a == "--reference") {
      reference = true;
    } else if (a == "--check") {
      check = true;
    } else if (a == "--layer") {
      layer = true;
    } else if (!a.empty() && a[0] == '-') {
      return fail("unknown or incomplete option '" + a + "' (see --help)");
    } else if (scenePath.empty()) {
      scenePath = a;
    } else {
      return fail("more than one scene file");
    }
  }
  if (scenePath.empty()) return fail("no scene file (see --help)");
  if (layer && reference && !check)
    return fail("--layer traces on the device; --reference alone never uses it");
  if (pipeline && !shaderPath.empty())
    return fail("--shader replaces the ray-query shader; --pipeline has its own stages");
  std::string text;
  if (!readFile(scenePath, text)) return fail("cannot read '" + scenePath + "'");
  auto scene = ommx::parseSceneJson(text, limits);
  if (!scene) return fail(scenePath + ": " + scene.message());

  std::vector<uint32_t> shader;
  if (!shaderPath.empty()) {
    std::string bytes;
    if (!readFile(shaderPath, bytes)) return fail("cannot read '" + shaderPath + "'");
    if (shaderPath.size() > 4 && shaderPath.substr(shaderPath.size() - 4) == ".spv") {
      if (bytes.size() % 4) return fail(shaderPath + ": not a whole number of 32-bit words");
      shader.resize(bytes.size() / 4);
      std::memcpy(shader.data(), bytes.data(), bytes.size());
    } else {
      ommx::GlslCompileOptions o;
      o.fileName = shaderPath;
      o.stage = "comp";
      o.includeDirs = {OMMX_GLSL_DIR, OMMX_TRACE_SHADER_DIR};
      auto compiled = ommx::compileGlsl(bytes, o);
      if (!compiled) return fail(compiled.message());
      shader = compiled->spirv;
    }
  }

  std::vector<ommx::RayTrace> results;
  std::string through;  // --check's summary names the layer it used
  if (reference && !check) {
    for (const auto& ray : scene->rays) results.push_back(ommx::traceReference(*scene, ray).trace);
  } else if (layer) {
    ommx::LayerTraceOptions lo;
    lo.pipeline = pipeline;
    auto traced = ommx::LayerTrace::create(*scene, shader, lo);
    if (!traced) return fail(traced.message());
    auto rays = (*traced)->trace();
    if (!rays) return fail(rays.message());
    results = std::move(*rays);
    through = " (through VK_LAYER_OMMX_opacity_micromap from " + (*traced)->layerSource() + ")";
    const auto messages = (*traced)->validationMessages();
    for (const auto& m : messages) std::fprintf(stderr, "validation: %s\n", m.c_str());
    if (!messages.empty()) return fail("the validation layer reported problems");
  } else {
    auto ctx = ommx::vk::Context::create();
    if (!ctx) return fail(ctx.message());
    auto traced = pipeline ? ommx::vk::tracePipelineOnDevice(**ctx, *scene)
                           : ommx::vk::traceOnDevice(**ctx, *scene, shader);
    if (!traced) return fail(traced.message());
    results = std::move(*traced);
    for (const auto& m : (*ctx)->validationMessages())
      std::fprintf(stderr, "validation: %s\n", m.c_str());
    if (!(*ctx)->validationMessages().empty())
      return fail("the validation layer reported problems");
  }

  const std::string json = ommx::traceResultsJson(results);
  if (outPath.empty()) {
    if (!check) std::fputs(json.c_str(), stdout);
  } else {
    std::ofstream out(outPath);
    out << json;
    if (!out) return fail("cannot write '" + outPath + "'");
  }
  if (!check) return 0;
  size_t disagreements = 0;
  for (uint32_t i = 0; i < results.size(); ++i) {
    const std::string problem = ommx::checkRay(*scene, i, results[i]);
    if (problem.empty()) continue;
    if (++disagreements <= 20) std::fprintf(stderr, "%s", problem.c_str());
  }
  std::printf("%s: %zu rays, %zu agree with the reference, %zu disagree%s\n", scenePath.c_str(),
              results.size(), results.size() - disagreements, disagreements, through.c_str());
  return disagreements ? 1 : 0;
}
