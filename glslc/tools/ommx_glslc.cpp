// ommx-glslc: compiles GLSL that uses GL_EXT_opacity_micromap and
// GL_EXT_opacity_micromap_ray_query_mode (which glslang 12 cannot) to the
// SPIR-V a conforming compiler emits; with --lower, also lowers it.
#include <cstdio>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

#include "lowering_cli.h"
#include "ommx/glslc/glsl_frontend.h"
#include "ommx/passes/lower_ray_queries.h"

namespace {

const char* kUsage = R"(Usage: ommx-glslc [options] <input.glsl> -o <output.spv|->

Compiles GLSL (stage from the file extension: .comp .vert .frag .rgen .rchit .rmiss ...)
with glslang, accepting GL_EXT_opacity_micromap_ray_query_mode:
  layout(constant_id = N) gl_EnableOpacityMicromapEXT;   -> OpSpecConstantFalse, SpecId N
  const bool gl_EnableOpacityMicromapEXT = true|false;    -> OpConstantTrue/False
and emitting OpExecutionModeId OpacityMicromapIdKHR, capabilities 5381/6032 and the
extension strings.

Options:
  -o <file|->            Output file. Required.
  -S <stage>             Shader stage (comp, vert, frag, rgen, rchit, rmiss, ...).
  -I<dir>, -I <dir>      Include directory (for #include "..." with GL_GOOGLE_include_directive).
  -D<name>[=<value>]     Define a macro.
  --target-env <env>     vulkan1.2 (default) or vulkan1.3.
  --lower                Also run the ommx lowering pass (as ommx-opt) on the result;
                         then --mode, --ommx-set, --ommx-binding, --registry-address,
                         --skip-validation and --print-stats apply as in ommx-opt.
  --help, --version
)";

int fail(const std::string& m) {
  std::fprintf(stderr, "%s\n",
               m.rfind("error", 0) == 0 || m.find(": error") != std::string::npos
                   ? m.c_str()
                   : ("error: " + m).c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  ommx::GlslCompileOptions compile;
  ommx::LoweringOptions lowering;
  std::string input, output;
  bool lower = false, printStats = false;
  std::string error;
  ommx::cli::ArgumentWalker args(argc, argv);
  while (args.next()) {
    const std::string& arg = args.name();
    auto take = args.taker();
    if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (arg == "--version") {
      std::printf(
          "ommx-glslc %s (glslang 12 front end for GL_EXT_opacity_micromap_ray_query_mode)\n",
          OMMX_VERSION);
      return 0;
    } else if (arg == "-o") {
      if (!take(output)) return fail("-o needs a file name");
    } else if (arg == "-S") {
      if (!take(compile.stage)) return fail("-S needs a stage");
    } else if (arg.rfind("-I", 0) == 0) {
      std::string dir = arg.substr(2);
      if (dir.empty() && !take(dir)) return fail("-I needs a directory");
      compile.includeDirs.push_back(dir);
    } else if (arg.rfind("-D", 0) == 0 && arg.size() > 2) {
      const std::string def = arg.substr(2);
      const size_t e = def.find('=');
      compile.defines.push_back(
          {def.substr(0, e), e == std::string::npos ? "" : def.substr(e + 1)});
    } else if (arg == "--lower") {
      lower = true;
    } else if (auto r = ommx::cli::parseLoweringOption(arg, take, lowering, printStats, error);
               r != ommx::cli::Parsed::kNotMine) {
      if (r == ommx::cli::Parsed::kError) return fail(error);
      compile.targetEnv = lowering.validation.targetEnv;
    } else if (arg.size() > 1 && arg[0] == '-') {
      return fail("unknown option '" + args.raw() + "' (see --help)");
    } else if (input.empty()) {
      input = arg;
    } else {
      return fail("more than one input file");
    }
  }
  if (input.empty()) return fail("no input file (see --help)");
  if (output.empty()) return fail("no output file: use -o <file> or -o -");
  std::ifstream in(input, std::ios::binary);
  if (!in) return fail("cannot open input file '" + input + "'");
  const std::string source((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  compile.fileName = input;
  auto compiled = ommx::compileGlsl(source, compile);
  if (!compiled) return fail(compiled.message());
  std::vector<uint32_t> words = compiled->spirv;
  if (lower) {
    auto lowered = ommx::lowerOpacityMicromaps(words, lowering);
    if (!lowered) return fail(lowered.message());
    ommx::cli::printNotes("ommx-glslc", lowered->notes);
    words = lowered->spirv;
    if (printStats) ommx::cli::printLoweringStats("ommx-glslc", lowered->stats);
  }
  if (output == "-") {
    std::fwrite(words.data(), 4, words.size(), stdout);
    return 0;
  }
  std::ofstream out(output, std::ios::binary);
  out.write(reinterpret_cast<const char*>(words.data()), std::streamsize(words.size() * 4));
  return out.good() ? 0 : fail("cannot write '" + output + "'");
}
