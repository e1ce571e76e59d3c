// ommx-opt: lowers SPIR-V that uses opacity micromaps to plain ray queries,
// in the conventions of spirv-opt.
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "lowering_cli.h"
#include "ommx/passes/lower_ray_queries.h"
#include "ommx/passes/lower_ray_tracing.h"

namespace {

const char* kUsage = R"(Usage: ommx-opt [options] <input.spv|-> -o <output.spv|->

Rewrites ray queries that use VK_EXT/KHR_opacity_micromap (GLSL_EXT_opacity_micromap,
GLSL_EXT_opacity_micromap_ray_query_mode) into plain VK_KHR_ray_query code that reads
the micromaps from the ommx table buffer (docs/table-layout.md).

Options:
  -o <file|->                Output file ('-' for stdout). Required.
  --mode=auto|ext|khr        Micromap semantics. auto (default): khr when the module
                             declares OpacityMicromapIdKHR, ext otherwise.
  --ommx-set <N>             Descriptor set of the table buffer
                             (default: one past the highest set the module uses).
  --ommx-binding <N>         Binding of the table buffer (default: 0).
  --registry-address <A>     Layer mode: read the ommx layer's registry at device
                             address A (0x... for hex) instead of a table buffer.
  --target-env <env>         auto (default), vulkan1.1, vulkan1.2 or vulkan1.3: the
                             validation rules (auto: vulkan1.3 for SPIR-V 1.6, else
                             vulkan1.2).
  --relax-block-layout, --uniform-buffer-standard-layout, --scalar-block-layout,
  --workgroup-scalar-block-layout, --skip-block-layout, --allow-localsizeid,
  --relax-logical-pointer
                             spirv-val's flags of the same names: what the device's
                             features allow.
  --skip-validation          Do not run spirv-val on the output.
                             An output that fails validation is an error only when
                             the input passes the same rules; otherwise a note on
                             stderr says validation was skipped and why.
  --print-stats              Print what was rewritten to stderr.

Ray-tracing stages (ray generation, any-hit, closest-hit, miss, intersection,
callable) are lowered for ray tracing pipelines (docs/ray-tracing.md), each on
its own. Every stage of a pipeline must bind the table at the same set, so
they need an explicit --ommx-set, unless --registry-address (layer mode, no
table) is given.
  --no-pipeline-micromaps    The pipeline is created without
                             VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT.
  --procedural-any-hit       The any-hit stage is named by procedural hit groups only:
                             its hit attribute (the intersection shader's) is left as
                             it is and no barycentrics are read.
  --supplied-any-hit         Write (no input) the any-hit shader to give triangle hit
                             groups that have none.
  --help                     Print this help.
  --version                  Print the version.
Options taking a value accept '--opt value' and '--opt=value'.
Exit status: 0 on success, 1 on any error.
)";

int fail(const std::string& message) {
  std::fprintf(stderr, "%s\n",
               message.rfind("error:", 0) == 0 ? message.c_str() : ("error: " + message).c_str());
  return 1;
}

bool readInput(const std::string& path, std::vector<uint32_t>& words, std::string& error) {
  std::vector<char> bytes;
  if (path == "-") {
    bytes.assign(std::istreambuf_iterator<char>(std::cin), std::istreambuf_iterator<char>());
  } else {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
      error = "cannot open input file '" + path + "'";
      return false;
    }
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  if (bytes.size() % 4) {
    error = "input '" + path + "' is " + std::to_string(bytes.size()) +
            " bytes, not a whole number of 32-bit words";
    return false;
  }
  words.resize(bytes.size() / 4);
  std::memcpy(words.data(), bytes.data(), bytes.size());
  return true;
}

// Whether the module has an entry point of a ray-tracing stage.
bool isRayTracingStage(const std::vector<uint32_t>& words) {
  for (size_t at = 5; at < words.size();) {
    const uint32_t count = words[at] >> 16, op = words[at] & 0xFFFFu;
    if (count == 0 || at + count > words.size()) return false;  // the pass reports it
    if (op == 15 /* OpEntryPoint */ && count > 1 && words[at + 1] >= 5313 && words[at + 1] <= 5318)
      return true;
    at += count;
  }
  return false;
}

bool writeOutput(const std::string& output, const std::vector<uint32_t>& out, std::string& error) {
  if (output == "-") {
    std::fwrite(out.data(), 4, out.size(), stdout);
    if (std::fflush(stdout) == 0) return true;
    error = "cannot write to stdout";
    return false;
  }
  std::ofstream file(output, std::ios::binary);
  if (!file) {
    error = "cannot open output file '" + output + "'";
    return false;
  }
  file.write(reinterpret_cast<const char*>(out.data()), std::streamsize(out.size() * 4));
  if (file.good()) return true;
  error = "cannot write output file '" + output + "'";
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  ommx::LoweringOptions options;
  std::string input, output;
  bool printStats = false, pipelineMicromaps = true, suppliedAnyHit = false, triangleHits = true;
  std::string error;
  ommx::cli::ArgumentWalker args(argc, argv);
  while (args.next()) {
    const std::string& arg = args.name();
    auto takeValue = args.taker();
    if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (arg == "--version") {
      std::printf("ommx-opt %s (SPIR-V lowering of VK_KHR/EXT_opacity_micromap)\n", OMMX_VERSION);
      return 0;
    } else if (arg == "--no-pipeline-micromaps") {
      pipelineMicromaps = false;
    } else if (arg == "--procedural-any-hit") {
      triangleHits = false;
    } else if (arg == "--supplied-any-hit") {
      suppliedAnyHit = true;
    } else if (arg == "-o") {
      if (!takeValue(output)) return fail("-o needs a file name");
    } else if (auto r = ommx::cli::parseLoweringOption(arg, takeValue, options, printStats, error);
               r != ommx::cli::Parsed::kNotMine) {
      if (r == ommx::cli::Parsed::kError) return fail(error);
    } else if (arg.size() > 1 && arg[0] == '-') {
      return fail("unknown option '" + args.raw() + "' (see --help)");
    } else if (input.empty()) {
      input = arg;
    } else {
      return fail("more than one input file ('" + input + "' and '" + arg + "')");
    }
  }
  if (output.empty()) return fail("no output file: use -o <file> or -o -");
  if (input.empty() && !suppliedAnyHit) return fail("no input file (see --help)");

  ommx::RayTracingStageOptions rt;
  rt.backend = options.backend;
  rt.micromapsEnabled = pipelineMicromaps;
  rt.triangleHits = triangleHits;
  rt.rayQuerySemantics = options.semantics;
  rt.validation = options.validation;
  std::vector<uint32_t> words;
  if (suppliedAnyHit) {
    if (!input.empty()) return fail("--supplied-any-hit takes no input file");
  } else if (!readInput(input, words, error)) {
    return fail(error);
  }
  if (suppliedAnyHit || isRayTracingStage(words)) {
    // Layer mode binds nothing, so the stages have no set to agree on.
    if (const auto* table = std::get_if<ommx::TableBackend>(&options.backend); table && !table->set)
      return fail(
          "a ray-tracing stage needs --ommx-set: every stage of the pipeline must bind the table "
          "at the same set, which one stage cannot choose alone (ommx::RayTracingLowering::"
          "lowerPipeline chooses it for the whole pipeline)");
    ommx::RayTracingLowering lowering;
    auto result = suppliedAnyHit ? lowering.suppliedAnyHit(rt) : lowering.lowerStage(words, rt);
    if (!result) return fail(result.message());
    ommx::cli::printNotes("ommx-opt", result->notes);
    if (printStats) {
      const auto& s = result->stats;
      const bool layerMode = std::holds_alternative<ommx::RegistryBackend>(s.backend);
      std::fprintf(stderr,
                   "ommx-opt: ray tracing: %u traceRayEXT, %u IncomingRayFlags reads, %u any-hit "
                   "and %u intersection prologues; %s",
                   s.traceRaySites, s.incomingFlagReads, s.anyHitPrologues, s.intersectionPrologues,
                   layerMode ? "layer mode: " : "");
      if (layerMode)
        std::fprintf(stderr, "%u custom index reads, no table\n", s.customIndexReads);
      else
        std::fprintf(stderr, "table %s set %u binding %u\n", s.tableBound ? "at" : "unused,",
                     std::get<ommx::TableBinding>(s.backend).set,
                     std::get<ommx::TableBinding>(s.backend).binding);
      if (s.rayQueries.tableBound || s.rayQueries.initializeSites)
        ommx::cli::printLoweringStats("ommx-opt", s.rayQueries);
    }
    return writeOutput(output, result->spirv, error) ? 0 : fail(error);
  }
  auto result = ommx::lowerOpacityMicromaps(words, options);
  if (!result) return fail(result.message());
  ommx::cli::printNotes("ommx-opt", result->notes);
  if (printStats) ommx::cli::printLoweringStats("ommx-opt", result->stats);
  return writeOutput(output, result->spirv, error) ? 0 : fail(error);
}
