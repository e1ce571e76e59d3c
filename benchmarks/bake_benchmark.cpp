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
// is reported, beside the figures issue 13 recorded for NVIDIA's Opacity
// Micro-Map SDK CPU baker (v1.9) on inputs of the same kind. Contradictions:
// random hit points whose micro-triangle state disagrees with the exact alpha
// test there. Exit status 1 if any.
//
// Usage: ommx-bench-bake [runs (default 7)] [threads (default 0: all cores)] [input filter]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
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
  double sdkSeconds, sdkUnknownPercent;  // recorded in issue 13 (< 0: not recorded)
  std::vector<double> times;
  Result<BakeResult> result = Status::error("not run");
};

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
  const int runs = argc > 1 ? std::max(1, std::atoi(argv[1])) : 7;
  const uint32_t threads = argc > 2 ? uint32_t(std::atoi(argv[2])) : 0;
  const std::string only = argc > 3 ? argv[3] : "";
  const uint64_t points = 2'000'000;

  const auto t0 = std::chrono::steady_clock::now();
  const AlphaImage circle = bench::circleTexture(), noise = bench::noiseTexture();
  const AlphaImage leaf = bench::leafTexture(512, 256, 0.9f);
  const bench::UvMesh grid = bench::gridMesh(100), cards = bench::cardMesh(300, 13);
  std::printf(
      "inputs generated in %.2f s; texels above 0.5: circle %.2f%%, noise %.2f%% (the "
      "noise texture of sessions 1-2, of the same construction but other lattice values: 42.94%%); "
      "leaf "
      "texels passing (alpha*0.9 >= 0.4): %.2f%%\n",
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
  inputs.push_back({"circle L5", &circle, &grid, gridTest, level(5), 0.649, 0.088});
  inputs.push_back({"noise L5", &noise, &grid, gridTest, level(5), 0.878, 0.391});
  inputs.push_back({"cards L5", &leaf, &cards, cardTest, level(5), 0.463, 29.68});
  inputs.push_back({"cards L7", &leaf, &cards, cardTest, level(7), 1.384, 7.56});
  inputs.push_back({"cards L9", &leaf, &cards, cardTest, level(9), -1, -1});
  inputs.push_back({"cards fp", &leaf, &cards, cardTest, footprint, -1, -1});
  inputs.push_back({"cards auto", &leaf, &cards, cardTest, automatic, 0.73, 19.0});
  std::erase_if(inputs, [&](const Input& in) { return in.name.find(only) == std::string::npos; });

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
    }

  std::printf("%-10s %8s %9s %6s %8s %8s %9s %9s %8s %10s %6s\n", "input", "ommx s", "SDK s*",
              "ratio", "opaque%", "transp%", "unknown%", "SDK unk%*", "area unk%", "bytes",
              "contra");
  int failures = 0;
  for (Input& in : inputs) {
    std::sort(in.times.begin(), in.times.end());
    const double median = in.times[in.times.size() / 2];
    const BakeStats& s = in.result->stats;
    const double n = double(s.microTriangles);
    const uint64_t bad = contradictions(in, *in.result, points);
    const uint64_t bytes = s.dataBytes + s.recordBytes + s.indexBytes;
    char sdk[32] = "-", ratio[32] = "-", sdkUnknown[32] = "-";
    if (in.sdkSeconds > 0) {
      std::snprintf(sdk, sizeof sdk, "%.3f", in.sdkSeconds);
      std::snprintf(ratio, sizeof ratio, "%.2fx", median / in.sdkSeconds);
      std::snprintf(sdkUnknown, sizeof sdkUnknown, "%.2f", in.sdkUnknownPercent);
    }
    std::printf("%-10s %8.3f %9s %6s %8.3f %8.3f %9.3f %9s %8.3f %10llu %6llu\n", in.name.c_str(),
                median, sdk, ratio, 100 * s.perState[1] / n, 100 * s.perState[0] / n,
                100 * (s.perState[2] + s.perState[3]) / n, sdkUnknown,
                100 * unknownArea(*in.result), (unsigned long long)bytes, (unsigned long long)bad);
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
      "(%d interleaved rounds, median per input; %llu random hit points per input; ommx threads: "
      "%s. * SDK: issue 13's recorded figures at 2 threads (grids: the same inputs; cards: its own "
      "600 cards of the same kind, not these); ratio = ommx / SDK)\n",
      runs, (unsigned long long)points, threads ? std::to_string(threads).c_str() : "all cores");
  return failures ? 1 : 0;
}
