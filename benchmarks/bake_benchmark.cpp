// The baker on generated inputs (benchmarks/bake_inputs.h):
// - circle and noise: 1024^2 float alpha, a 100x100-quad UV grid (20,000
//   triangles), level 5, 4-state, bilinear, clamp, opaque where alpha > 0.5;
// - cards: 300 foliage cards (600 triangles) over a 512x256 leaf texture,
//   REPEAT on u and MIRRORED_REPEAT on v, alpha times 0.9, opaque where
//   alpha >= 0.4 (glTF MASK), bilinear, 4-state, levels 5, 7, 9, the
//   footprint rule ("fp": a level per triangle from its texel footprint, 4
//   texels per micro-triangle) and automatic levels as ommx-bake's default
//   ("auto": one level finer, lowered where it costs least until the state
//   data is no more than fp's).
// Runs are interleaved (every input once per round) and the median per input
// is reported. Contradictions: random hit points whose micro-triangle state
// disagrees with the exact alpha test there. Exit status 1 if any.
//
// Usage: ommx-bench-bake [runs (default 7)] [threads (default 0: all cores)] [input filter]
//                        [--sdk-bake PATH]
//
// --sdk-bake PATH: another baker measured on the same inputs in the same run,
// interleaved with ommx (ommx then PATH, input by input, round by round), its
// median and ommx / PATH printed beside ommx's. The inputs with a fixed level
// and "cards fp" (its dynamic subdivision) are given to it; "cards auto" has
// no counterpart. PATH is run as `PATH REQUEST` once per input and round;
// REQUEST is a text file of "key value" lines:
//   alpha FILE      float32 texels, little-endian, row-major: texel (x, y) at
//                   y * width + x, u along x, v along y
//   width W, height H
//   uvs FILE        float32 (u, v) per vertex; indices FILE: uint32, 3 per triangle
//   cutoff C, compare greater|greater-equal (opaque where alpha <compare> C)
//   filter bilinear, address-u / address-v clamp|repeat|mirrored-repeat
//   format 4        (4-state)
//   level L         a fixed subdivision level, or
//   texels-per-micro-triangle T   a level per triangle from its texel footprint
//   threads N       (0: all cores)
// and PATH prints, as its last line on stdout, "seconds S unknown U": the
// bake's own time in seconds (input files read before the clock starts) and
// the unknown share of its micro-triangles in percent; exit status 0.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "bake_inputs.h"
#include "ommx/assets/bake.h"
#include "ommx/core/bird_curve.h"

using namespace ommx;

namespace {

struct Input {
  std::string name;
  const AlphaImage* image;
  const bench::UvMesh* mesh;
  AlphaTest test;
  BakeOptions options;
  std::vector<double> times;
  Result<BakeResult> result = Status::error("not run");
  std::string request;  // for --sdk-bake: its request file ("" when it has no counterpart)
  std::vector<double> sdkTimes;
  double sdkUnknownPercent = 0;
};

const char* addressName(TextureAddress a) {
  return a == TextureAddress::kRepeat           ? "repeat"
         : a == TextureAddress::kMirroredRepeat ? "mirrored-repeat"
                                                : "clamp";
}

template <class T>
bool writeRaw(const std::string& path, const std::vector<T>& v) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
  return bool(out);
}

// Writes `in`'s request for the other baker into `dir` (see the top of the
// file); the texture and mesh files are shared by the inputs that share them.
bool writeRequest(Input& in, const std::string& dir, size_t index) {
  const std::string base = dir + "/input" + std::to_string(index);
  if (!writeRaw(base + ".alpha", in.image->alpha) || !writeRaw(base + ".uvs", in.mesh->uvs) ||
      !writeRaw(base + ".indices", in.mesh->indices))
    return false;
  in.request = base + ".request";
  std::ofstream r(in.request);
  r.precision(9);  // the cutoff as the float it is
  r << "alpha " << base << ".alpha\nwidth " << in.image->width << "\nheight " << in.image->height
    << "\nuvs " << base << ".uvs\nindices " << base << ".indices\ncutoff " << in.test.cutoff
    << "\ncompare "
    << (in.test.compare == AlphaCompare::kGreaterEqual ? "greater-equal" : "greater")
    << "\nfilter bilinear\naddress-u " << addressName(in.test.addressU) << "\naddress-v "
    << addressName(in.test.addressV) << "\nformat 4\n";
  if (in.options.automaticLevel)
    r << "texels-per-micro-triangle " << in.options.texelsPerMicroTriangle << "\n";
  else
    r << "level " << in.options.subdivisionLevel << "\n";
  r << "threads " << in.options.threads << "\n";
  return bool(r);
}

// Runs the other baker on `in`'s request; false (with a message) if it fails.
bool runSdk(const std::string& sdk, Input& in) {
  const std::string command = "'" + sdk + "' '" + in.request + "'";
  FILE* p = popen(command.c_str(), "r");
  if (!p) return false;
  char line[512];
  double seconds = -1, unknown = -1;
  while (std::fgets(line, sizeof line, p))
    std::sscanf(line, "seconds %lf unknown %lf", &seconds, &unknown);
  const int status = pclose(p);
  if (status != 0 || seconds < 0 || unknown < 0) {
    std::fprintf(stderr, "%s: %s: exit status %d, no \"seconds S unknown U\" line\n",
                 in.name.c_str(), command.c_str(), status);
    return false;
  }
  in.sdkTimes.push_back(seconds);
  in.sdkUnknownPercent = unknown;
  return true;
}

// Random hit points: the state of the micro-triangle hit must agree with the
// alpha test there wherever it is known.
uint64_t contradictions(const Input& in, const BakeResult& r, uint64_t points) {
  auto micromap = r.micromap();
  if (!micromap) {
    std::fprintf(stderr, "%s: %s\n", in.name.c_str(), micromap.message().c_str());
    return points;
  }
  bench::Stream rng{2026};
  const auto& mesh = *in.mesh;
  const uint32_t triangles = uint32_t(mesh.indices.size() / 3);
  uint64_t bad = 0;
  for (uint64_t k = 0; k < points; ++k) {
    const uint32_t t = uint32_t(rng.next() % triangles);
    double b1 = rng.unit(), b2 = rng.unit();
    if (b1 + b2 > 1) b1 = 1 - b1, b2 = 1 - b2;
    const uint32_t* v = &mesh.indices[3 * t];
    double uv[2];
    for (int c = 0; c < 2; ++c) {  // in double: float differences of UVs round
      const double a = mesh.uvs[2 * v[0] + c], p = mesh.uvs[2 * v[1] + c],
                   q = mesh.uvs[2 * v[2] + c];
      uv[c] = a + b1 * (p - a) + b2 * (q - a);
    }
    const bool passes = in.test.passes(sampleAlpha(*in.image, in.test, uv[0], uv[1]));
    const int64_t idx = r.signedIndices[t];
    const MicromapState state =
        idx < 0 ? MicromapState(-1 - idx) : micromap->stateAt(uint32_t(idx), float(b1), float(b2));
    if ((state == MicromapState::kOpaque && !passes) ||
        (state == MicromapState::kTransparent && passes))
      ++bad;
  }
  return bad;
}

// Unknown share of the surface, every mesh triangle weighing the same (with
// per-triangle levels the micro-triangle count alone over-weights the finest).
double unknownArea(const BakeResult& r) {
  auto micromap = r.micromap();
  double sum = 0;
  for (size_t t = 0; t < r.signedIndices.size(); ++t) {
    const int64_t idx = r.signedIndices[t];
    if (idx < 0) {
      sum += idx <= -3 ? 1 : 0;
      continue;
    }
    const uint32_t level = r.levels[t], n = microTriangleCount(level);
    uint32_t unknown = 0;
    for (uint32_t m = 0; m < n; ++m) {
      const MicromapState s = micromap->state(uint32_t(idx), m);
      unknown += s == MicromapState::kUnknownOpaque || s == MicromapState::kUnknownTransparent;
    }
    sum += double(unknown) / n;
  }
  return sum / double(r.signedIndices.size());
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> positional;
  std::string sdk;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--sdk-bake") == 0 && i + 1 < argc)
      sdk = argv[++i];
    else if (std::strncmp(argv[i], "--sdk-bake=", 11) == 0)
      sdk = argv[i] + 11;
    else if (argv[i][0] == '-' && argv[i][1] == '-') {
      std::fprintf(stderr, "ommx-bench-bake: unknown or incomplete option '%s'\n", argv[i]);
      return 2;
    } else
      positional.push_back(argv[i]);
  }
  const int runs = positional.size() > 0 ? std::max(1, std::atoi(positional[0].c_str())) : 7;
  const uint32_t threads = positional.size() > 1 ? uint32_t(std::atoi(positional[1].c_str())) : 0;
  const std::string only = positional.size() > 2 ? positional[2] : "";
  const uint64_t points = 2'000'000;

  const auto t0 = std::chrono::steady_clock::now();
  const AlphaImage circle = bench::circleTexture(), noise = bench::noiseTexture();
  const AlphaImage leaf = bench::leafTexture(512, 256, 0.9f);
  const bench::UvMesh grid = bench::gridMesh(100), cards = bench::cardMesh(300, 13);
  std::printf(
      "inputs generated in %.2f s; texels above 0.5: circle %.2f%%, noise %.2f%%; leaf texels "
      "passing (alpha*0.9 >= 0.4): %.2f%%\n",
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
      100 * bench::fractionAbove(circle, 0.5f), 100 * bench::fractionAbove(noise, 0.5f),
      100 * bench::fractionAbove(leaf, std::nextafter(0.4f, 0.0f)));

  AlphaTest gridTest;  // bilinear, clamp, > 0.5
  AlphaTest cardTest;
  cardTest.cutoff = 0.4f;
  cardTest.compare = AlphaCompare::kGreaterEqual;
  cardTest.addressU = TextureAddress::kRepeat;
  cardTest.addressV = TextureAddress::kMirroredRepeat;
  BakeOptions fixed;
  fixed.format = kFormat4State;
  fixed.threads = threads;
  auto level = [&](uint32_t l) {
    BakeOptions o = fixed;
    o.subdivisionLevel = l;
    return o;
  };
  // Automatic levels as ommx-bake uses them by default (4 texels per
  // micro-triangle, redistributed within the footprint rule's bytes), and the
  // footprint rule alone (what the SDK's dynamic subdivision does) for the
  // same-bytes comparison.
  BakeOptions footprint = fixed;
  footprint.automaticLevel = true;
  footprint.texelsPerMicroTriangle = 4;
  BakeOptions automatic = footprint;
  automatic.redistribute = true;

  std::vector<Input> inputs;
  inputs.push_back({"circle L5", &circle, &grid, gridTest, level(5)});
  inputs.push_back({"noise L5", &noise, &grid, gridTest, level(5)});
  inputs.push_back({"cards L5", &leaf, &cards, cardTest, level(5)});
  inputs.push_back({"cards L7", &leaf, &cards, cardTest, level(7)});
  inputs.push_back({"cards L9", &leaf, &cards, cardTest, level(9)});
  inputs.push_back({"cards fp", &leaf, &cards, cardTest, footprint});
  inputs.push_back({"cards auto", &leaf, &cards, cardTest, automatic});
  std::erase_if(inputs, [&](const Input& in) { return in.name.find(only) == std::string::npos; });

  std::string requestDir;
  if (!sdk.empty()) {
    char dir[] = "/tmp/ommx-bench-bake.XXXXXX";
    if (!mkdtemp(dir)) {
      std::perror("mkdtemp");
      return 1;
    }
    requestDir = dir;
    for (size_t i = 0; i < inputs.size(); ++i)
      if (!inputs[i].options.redistribute && !writeRequest(inputs[i], requestDir, i)) {
        std::fprintf(stderr, "cannot write the request files in %s\n", dir);
        return 1;
      }
  }

  for (int r = 0; r < runs; ++r)
    for (Input& in : inputs) {
      BakeMesh m{in.mesh->uvs, in.mesh->indices, {}, std::span(in.image, 1)};
      const auto start = std::chrono::steady_clock::now();
      in.result = bakeOpacityMicromap(m, in.test, in.options);
      in.times.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      if (!in.result) {
        std::fprintf(stderr, "%s: %s\n", in.name.c_str(), in.result.message().c_str());
        return 1;
      }
      if (!in.request.empty() && !runSdk(sdk, in)) return 1;
    }
  if (!requestDir.empty()) std::filesystem::remove_all(requestDir);

  const bool withSdk = !sdk.empty();
  if (withSdk)
    std::printf("%-10s %8s %8s %6s %8s %8s %9s %8s %8s %10s %6s\n", "input", "ommx s", "SDK s",
                "ratio", "opaque%", "transp%", "unknown%", "SDK unk%", "area unk%", "bytes",
                "contra");
  else
    std::printf("%-10s %8s %8s %8s %9s %8s %10s %6s\n", "input", "ommx s", "opaque%", "transp%",
                "unknown%", "area unk%", "bytes", "contra");
  int failures = 0;
  for (Input& in : inputs) {
    std::sort(in.times.begin(), in.times.end());
    const double median = in.times[in.times.size() / 2];
    const BakeStats& s = in.result->stats;
    const double n = double(s.microTriangles);
    const uint64_t bad = contradictions(in, *in.result, points);
    const uint64_t bytes = s.dataBytes + s.recordBytes + s.indexBytes;
    if (withSdk) {
      char sdkMedian[32] = "-", ratio[32] = "-", sdkUnknown[32] = "-";
      if (!in.sdkTimes.empty()) {
        std::sort(in.sdkTimes.begin(), in.sdkTimes.end());
        const double sdkSeconds = in.sdkTimes[in.sdkTimes.size() / 2];
        std::snprintf(sdkMedian, sizeof sdkMedian, "%.3f", sdkSeconds);
        std::snprintf(ratio, sizeof ratio, "%.2fx", median / sdkSeconds);
        std::snprintf(sdkUnknown, sizeof sdkUnknown, "%.2f", in.sdkUnknownPercent);
      }
      std::printf("%-10s %8.3f %8s %6s %8.3f %8.3f %9.3f %8s %8.3f %10llu %6llu\n", in.name.c_str(),
                  median, sdkMedian, ratio, 100 * s.perState[1] / n, 100 * s.perState[0] / n,
                  100 * (s.perState[2] + s.perState[3]) / n, sdkUnknown,
                  100 * unknownArea(*in.result), (unsigned long long)bytes,
                  (unsigned long long)bad);
    } else {
      std::printf("%-10s %8.3f %8.3f %8.3f %9.3f %8.3f %10llu %6llu\n", in.name.c_str(), median,
                  100 * s.perState[1] / n, 100 * s.perState[0] / n,
                  100 * (s.perState[2] + s.perState[3]) / n, 100 * unknownArea(*in.result),
                  (unsigned long long)bytes, (unsigned long long)bad);
    }
    if (in.options.automaticLevel) {  // the levels chosen
      std::map<uint32_t, uint32_t> histogram;
      for (uint32_t l : in.result->levels) ++histogram[l];
      std::printf("           levels:");
      for (auto [l, count] : histogram) std::printf(" %u:%u", l, count);
      std::printf("\n");
    }
    std::printf("           %s\n", s.summary().c_str());
    failures += bad != 0;
  }
  std::printf(
      "(%d interleaved rounds, median per input; %llu random hit points per input; threads: "
      "%s%s)\n",
      runs, (unsigned long long)points, threads ? std::to_string(threads).c_str() : "all cores",
      withSdk ? ("; SDK: " + sdk +
                 " on the same inputs, after ommx in every round; ratio = "
                 "ommx / SDK")
                    .c_str()
              : "");
  return failures ? 1 : 0;
}
