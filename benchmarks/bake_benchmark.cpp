// The baker on the shared benchmark inputs (../shared/testdata/alpha): a
// 1024^2 float alpha texture, a 100x100-quad UV grid (20,000 triangles),
// level 5, 4-state, bilinear, clamp, opaque where alpha > 0.5. Prints the
// median time of several bakes, the state percentages, and contradictions
// found by checking random hit points against the alpha test; beside the
// figures recorded for NVIDIA's Opacity Micro-Map SDK CPU baker (v1.9) on
// this machine kind.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "ommx/assets/bake.h"
#include "ommx/core/bird_curve.h"

using namespace ommx;

namespace {

bool loadF32(const std::string& path, AlphaImage& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  out.width = out.height = 1024;
  out.alpha.resize(1024 * 1024);
  in.read(reinterpret_cast<char*>(out.alpha.data()), std::streamsize(out.alpha.size() * 4));
  return bool(in);
}

struct Grid {
  std::vector<float> uvs;
  std::vector<uint32_t> indices;
};

Grid grid() {
  Grid g;
  for (int j = 0; j <= 100; ++j)
    for (int i = 0; i <= 100; ++i) g.uvs.push_back(i / 100.0f), g.uvs.push_back(j / 100.0f);
  for (int j = 0; j < 100; ++j)
    for (int i = 0; i < 100; ++i) {
      const uint32_t a = j * 101 + i, b = a + 1, c = a + 101, d = c + 1;
      g.indices.insert(g.indices.end(), {a, b, c, b, d, c});
    }
  return g;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : OMMX_TESTDATA_DIR "/alpha";
  const int runs = argc > 2 ? std::atoi(argv[2]) : 7;
  const uint64_t points = 2'000'000;
  const Grid mesh = grid();
  struct Anchor {
    const char* name;
    double seconds, unknownPercent;
  };
  const Anchor anchors[] = {{"circle", 0.66, 0.09}, {"noise", 1.05, 0.39}};
  std::printf("%-7s %9s %9s %7s %9s %9s %9s %14s   %s\n", "input", "ommx s", "NV SDK s", "speedup",
              "opaque%", "transp%", "unknown%", "contradictions", "(NV SDK unknown%)");
  int failures = 0;
  for (const Anchor& a : anchors) {
    AlphaImage image;
    if (!loadF32(dir + "/" + a.name + "_1024.f32", image)) {
      std::fprintf(stderr, "cannot read %s/%s_1024.f32\n", dir.c_str(), a.name);
      return 1;
    }
    AlphaTest test;  // bilinear, clamp, > 0.5
    BakeOptions options;
    options.format = kFormat4State;
    options.subdivisionLevel = 5;
    BakeMesh m{mesh.uvs, mesh.indices, {}, std::span(&image, 1)};
    std::vector<double> times;
    Result<BakeResult> result = Status::error("not run");
    for (int r = 0; r < runs; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      result = bakeOpacityMicromap(m, test, options);
      times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      if (!result) {
        std::fprintf(stderr, "%s\n", result.message().c_str());
        return 1;
      }
    }
    std::sort(times.begin(), times.end());
    const double median = times[times.size() / 2];
    const BakeStats& s = result->stats;
    const double n = double(s.microTriangles);

    // Random hit points: the state of the micro-triangle hit must agree with
    // the alpha test there wherever it is known.
    auto micromap = result->micromap();
    if (!micromap) return std::fprintf(stderr, "%s\n", micromap.message().c_str()), 1;
    std::mt19937_64 rng(2026);
    std::uniform_real_distribution<double> unit(0, 1);
    uint64_t contradictions = 0;
    for (uint64_t k = 0; k < points; ++k) {
      const uint32_t t = uint32_t(rng() % 20000);
      double b1 = unit(rng), b2 = unit(rng);
      if (b1 + b2 > 1) b1 = 1 - b1, b2 = 1 - b2;
      const uint32_t* v = &mesh.indices[3 * t];
      const double u = mesh.uvs[2 * v[0]] + b1 * (mesh.uvs[2 * v[1]] - mesh.uvs[2 * v[0]]) +
                       b2 * (mesh.uvs[2 * v[2]] - mesh.uvs[2 * v[0]]);
      const double w = mesh.uvs[2 * v[0] + 1] +
                       b1 * (mesh.uvs[2 * v[1] + 1] - mesh.uvs[2 * v[0] + 1]) +
                       b2 * (mesh.uvs[2 * v[2] + 1] - mesh.uvs[2 * v[0] + 1]);
      const bool passes = test.passes(sampleAlpha(image, test, u, w));
      const int64_t idx = result->signedIndices[t];
      MicromapState state;
      if (idx < 0)
        state = MicromapState(-1 - idx);
      else
        state = micromap->stateAt(uint32_t(idx), float(b1), float(b2));
      if ((state == MicromapState::kOpaque && !passes) ||
          (state == MicromapState::kTransparent && passes))
        ++contradictions;
    }
    const double unknown = 100 * (s.perState[2] + s.perState[3]) / n;
    std::printf("%-7s %9.3f %9.2f %6.2fx %9.3f %9.3f %9.3f %14llu   (%.2f)\n", a.name, median,
                a.seconds, a.seconds / median, 100 * s.perState[1] / n, 100 * s.perState[0] / n,
                unknown, (unsigned long long)contradictions, a.unknownPercent);
    std::printf("        %s\n", s.summary().c_str());
    failures += contradictions != 0;
  }
  std::printf(
      "(%d bakes per input, median; %llu random points per input; ommx threads: all cores)\n", runs,
      (unsigned long long)points);
  return failures ? 1 : 0;
}
