// ommx-bake: bakes opacity micromaps for every alpha-masked primitive of a
// glTF asset and writes them with EXT_mesh_opacity_micromap.
#include <unistd.h>

#include "tinygltf_includes.h"

#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>

#include "ommx/assets/gltf_micromap.h"

namespace {

const char* kUsage = R"(Usage: ommx-bake <model.gltf|.glb> -o <baked.gltf|.glb> [options]

Bakes an opacity micromap for every primitive whose material has alphaMode MASK (base
colour texture alpha times baseColorFactor alpha, alphaCutoff, the texture's sampler) and
stores it with the glTF extension EXT_mesh_opacity_micromap (listed in extensionsUsed).
Everything else in the asset is kept.

Options:
  --format 2|4            2- or 4-state micromaps (default 4)
  --level N               one fixed subdivision level for every triangle
  (no --level)            automatic levels: a level per triangle from its texel footprint
                          and --texels-per-micro, baked one level finer and then lowered
                          where that adds the least unknown area, until the state data is
                          what the footprint rule alone would use (or --budget); the levels
                          chosen are reported
  --footprint-only        automatic levels from the footprint rule alone
  --max-level N           upper bound for automatic levels (default 10)
  --texels-per-micro F    automatic target: texels per micro-triangle (default 4)
  --budget BYTES          lower levels where it costs least until the state data fits
  --resolve opaque|transparent|majority   2-state: the state of undecided micro-triangles
  --target khr|ext        ext forbids UINT8 micromap indices (default khr)
  --no-special            never use special indices for uniform triangles
  --no-dedupe             store identical triangles separately
  --max-memory BYTES      refuse a bake whose classification would need more working
                          memory (one byte per micro-triangle; default 2 GiB, 0: no limit)
  --threads N             worker threads (default: all cores)
  --debug-png PREFIX      write PREFIX<mesh>_<primitive>.png: states over the texture in UV space
  --quiet                 no progress or statistics
  --help
Ctrl-C cancels a bake (nothing is written).
)";

std::atomic<bool> interrupted{false};
void onSigint(int) { interrupted = true; }

int fail(const std::string& m) {
  std::fprintf(stderr, "ommx-bake: %s\n", m.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string input, output, debugPrefix;
  ommx::BakeOptions options;
  options.automaticLevel = true;
  options.redistribute = true;
  options.texelsPerMicroTriangle = 4;
  bool quiet = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "ommx-bake: %s needs a value\n", a.c_str());
        std::exit(1);
      }
      return argv[++i];
    };
    // Every numeric option is checked whole: "5x", "3.5" for a count, "-5"
    // and "1e999" are refused naming the option.
    auto number = [&](double lo, double hi, bool integral) {
      const std::string v = value();
      char* end = nullptr;
      errno = 0;
      const double d = std::strtod(v.c_str(), &end);
      const bool whole = !integral || d == std::floor(d);
      if (v.empty() || !end || *end || errno == ERANGE || !(d >= lo && d <= hi) || !whole) {
        std::fprintf(stderr, "ommx-bake: %s: '%s' is not %s in %.15g..%.15g\n", a.c_str(),
                     v.c_str(), integral ? "an integer" : "a number", lo, hi);
        std::exit(1);
      }
      return d;
    };
    auto integer = [&](double lo, double hi) { return number(lo, hi, true); };
    if (a == "--help" || a == "-h") return std::fputs(kUsage, stdout), 0;
    if (a == "-o")
      output = value();
    else if (a == "--format") {
      const double f = integer(2, 4);
      if (f != 2 && f != 4) return fail("--format: expected 2 or 4");
      options.format = f == 2 ? ommx::kFormat2State : ommx::kFormat4State;
    } else if (a == "--level") {
      options.subdivisionLevel = uint32_t(integer(0, 12));
      options.automaticLevel = false;
    } else if (a == "--auto") {  // the default; kept for scripts that ask for it
      options.automaticLevel = true;
    } else if (a == "--footprint-only") {
      options.automaticLevel = true;
      options.redistribute = false;
    } else if (a == "--max-level")
      options.maxSubdivisionLevel = uint32_t(integer(0, 12));
    else if (a == "--texels-per-micro")
      options.texelsPerMicroTriangle = float(number(1e-3, 1e6, false));
    else if (a == "--budget")
      options.memoryBudget = uint64_t(integer(1, 1e15));
    else if (a == "--max-memory")
      options.maxWorkingBytes = uint64_t(integer(0, 1e15));
    else if (a == "--threads")
      options.threads = uint32_t(integer(1, 1024));
    else if (a == "--no-special")
      options.specialIndices = false;
    else if (a == "--no-dedupe")
      options.deduplicate = false;
    else if (a == "--debug-png")
      debugPrefix = value();
    else if (a == "--quiet")
      quiet = true;
    else if (a == "--resolve") {
      const std::string r = value();
      if (r == "opaque")
        options.resolve2State = ommx::UnknownResolution::kOpaque;
      else if (r == "transparent")
        options.resolve2State = ommx::UnknownResolution::kTransparent;
      else if (r == "majority")
        options.resolve2State = ommx::UnknownResolution::kMajority;
      else
        return fail("--resolve: expected opaque, transparent or majority");
    } else if (a == "--target") {
      const std::string t = value();
      if (t != "khr" && t != "ext") return fail("--target: expected khr or ext");
      options.allowUint8Indices = t == "khr";
    } else if (!a.empty() && a[0] == '-') {
      return fail("unknown option '" + a + "' (see --help)");
    } else if (input.empty()) {
      input = a;
    } else {
      return fail("more than one input");
    }
  }
  if (input.empty() || output.empty())
    return fail("usage: ommx-bake <model.gltf> -o <baked.gltf> (see --help)");
  auto model = ommx::loadGltf(input);
  if (!model) return fail(model.message());
  auto existing = ommx::readGltfMicromaps(*model);
  if (!existing) return fail(input + ": " + existing.message());

  std::signal(SIGINT, onSigint);
  const bool tty = !quiet && isatty(2);
  int baked = 0;
  for (size_t mi = 0; mi < model->meshes.size(); ++mi)
    for (size_t pi = 0; pi < model->meshes[mi].primitives.size(); ++pi) {
      const std::string where =
          "meshes[" + std::to_string(mi) + "].primitives[" + std::to_string(pi) + "]";
      auto prim = ommx::readGltfBakeInput(*model, mi, pi);
      if (!prim) return fail(input + ": " + prim.message());
      if (!prim->bake) continue;
      if (prim->vertexColors && !quiet)
        std::fprintf(stderr, "ommx-bake: %s: COLOR_0 alpha is not part of the bake\n",
                     where.c_str());
      const ommx::AlphaTest& test = prim->test;

      ommx::BakeOptions o = options;
      o.progress = [&](const ommx::BakeProgress& pr) {
        if (tty)
          std::fprintf(stderr, "\r%s: %u/%u triangles", where.c_str(), pr.trianglesDone,
                       pr.triangleCount);
        return !interrupted.load();
      };
      const ommx::BakeMesh mesh = prim->mesh();
      auto result = ommx::bakeOpacityMicromap(mesh, test, o);
      if (tty) std::fputc('\n', stderr);
      if (!result) return fail(input + ": " + where + ": " + result.message());
      if (!quiet) {
        std::fprintf(stderr, "%s: %s\n", where.c_str(), result->stats.summary().c_str());
        if (o.automaticLevel) {
          uint32_t histogram[13] = {};
          for (uint32_t l : result->levels) ++histogram[l];
          std::string line;
          for (uint32_t l = 0; l < 13; ++l)
            if (histogram[l]) line += " " + std::to_string(l) + ":" + std::to_string(histogram[l]);
          std::fprintf(stderr, "%s: levels chosen (level:triangles):%s\n", where.c_str(),
                       line.c_str());
        }
      }
      if (!debugPrefix.empty()) {
        const std::string png =
            debugPrefix + std::to_string(mi) + "_" + std::to_string(pi) + ".png";
        if (auto s = ommx::writeBakeDebugPng(png, mesh, test, *result); !s)
          return fail(s.message());
      }
      if (auto s = ommx::addGltfMicromap(*model, int(mi), int(pi), *result); !s)
        return fail(s.message());
      ++baked;
    }
  if (auto s = ommx::saveGltf(*model, output); !s) return fail(s.message());
  if (!quiet)
    std::fprintf(stderr, "ommx-bake: %d primitive(s) baked into %s\n", baked, output.c_str());
  return 0;
}
