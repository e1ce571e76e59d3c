#include "ommx/core/bird_curve.h"

#include <gtest/gtest.h>

#include <bit>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <tuple>

using namespace ommx;

namespace {

struct Vector {
  uint32_t level, uBits, vBits, index;
  int line;
};

std::vector<Vector> loadVectors() {
  std::ifstream in(OMMX_TESTDATA_DIR "/bird_curve_vectors.txt");
  std::vector<Vector> out;
  std::string text;
  int line = 0;
  while (std::getline(in, text)) {
    ++line;
    if (text.empty() || text[0] == '#') continue;
    std::istringstream ss(text);
    Vector v{};
    v.line = line;
    ss >> std::dec >> v.level >> std::hex >> v.uBits >> v.vBits >> std::dec >> v.index;
    if (!ss)
      ADD_FAILURE() << "bird_curve_vectors.txt:" << line << ": cannot parse '" << text << "'";
    out.push_back(v);
  }
  return out;
}

}  // namespace

TEST(BirdCurve, MatchesReferenceVectorsExactly) {
  const std::vector<Vector> vectors = loadVectors();
  // The README promises 8,645 lines; a short read must not pass quietly.
  ASSERT_EQ(vectors.size(), 8645u) << "missing " OMMX_TESTDATA_DIR "/bird_curve_vectors.txt?";
  int clampedSeen = 0;
  for (const Vector& v : vectors) {
    const float u = std::bit_cast<float>(v.uBits), w = std::bit_cast<float>(v.vBits);
    if (u < 0 || w < 0 || u + w > 1) ++clampedSeen;
    ASSERT_EQ(birdCurveIndex(u, w, v.level), v.index)
        << "line " << v.line << ": level " << v.level << " u " << u << " v " << w;
  }
  EXPECT_GT(clampedSeen, 100) << "the vectors should exercise points outside the triangle";
}

TEST(BirdCurve, KnownSmallLevels) {
  // Level 0 is one triangle; level 1 has four, and the centre one (inverted)
  // is index 1 in the bird curve's order.
  EXPECT_EQ(birdCurveIndex(0.3f, 0.3f, 0), 0u);
  EXPECT_EQ(birdCurveIndex(0.3f, 0.3f, 1), 1u);
  EXPECT_EQ(birdCurveIndex(0.1f, 0.1f, 1), 0u);
}

// Every micro-triangle at levels 0..10, and a random sample at 11..15: the
// inverse's centroid maps back to the same index.
TEST(BirdCurve, InverseRoundTripsThroughCentroid) {
  std::mt19937 rng(1234);
  for (uint32_t level = 0; level <= kMaxSubdivisionLevel; ++level) {
    const uint64_t count = uint64_t(1) << (2 * level);
    const uint64_t samples = level <= 10 ? count : 200000;
    std::uniform_int_distribution<uint32_t> pick(0, uint32_t(count - 1));
    for (uint64_t k = 0; k < samples; ++k) {
      const uint32_t index = level <= 10 ? uint32_t(k) : pick(rng);
      const auto vtx = microTriangleVertices(index, level);
      const float cu = float((vtx[0].u + vtx[1].u + vtx[2].u) / 3.0);
      const float cv = float((vtx[0].v + vtx[1].v + vtx[2].v) / 3.0);
      ASSERT_EQ(birdCurveIndex(cu, cv, level), index) << "level " << level;
    }
  }
}

// The cells of levels 0..10 tile the base triangle: all inside, counter-
// clockwise, distinct, areas summing to the whole, and every edge shared by
// exactly two micro-triangles unless it lies on the base triangle's boundary.
TEST(BirdCurve, MicroTrianglesTileTheBaseTriangle) {
  for (uint32_t level = 0; level <= 10; ++level) {
    const uint32_t n = 1u << level;
    const uint32_t count = 1u << (2 * level);
    std::set<std::tuple<uint32_t, uint32_t, bool>> cells;
    // Edges as lattice vertex pairs (vertex = (iu, iv) in units of 1/n).
    std::map<std::pair<uint64_t, uint64_t>, int> edges;
    double area = 0;
    for (uint32_t i = 0; i < count; ++i) {
      const MicroTriangleCell c = birdCurveCell(i, level);
      ASSERT_LE(c.iu + c.iv + (c.upright ? 0u : 1u), n - 1) << "level " << level << " index " << i;
      ASSERT_TRUE(cells.insert({c.iu, c.iv, c.upright}).second) << "duplicate cell, index " << i;
      const auto v = microTriangleVertices(c, level);
      const double a2 =
          (v[1].u - v[0].u) * (v[2].v - v[0].v) - (v[2].u - v[0].u) * (v[1].v - v[0].v);
      ASSERT_GT(a2, 0) << "not counter-clockwise, index " << i;
      area += a2 / 2;
      for (int e = 0; e < 3; ++e) {
        auto key = [&](const Barycentric& b) {
          return uint64_t(std::llround(b.u * n)) << 32 | uint64_t(std::llround(b.v * n));
        };
        uint64_t a = key(v[e]), b = key(v[(e + 1) % 3]);
        if (a > b) std::swap(a, b);
        ++edges[{a, b}];
      }
    }
    EXPECT_NEAR(area, 0.5, 1e-9) << "level " << level;  // the base triangle's area in (u, v)
    uint32_t boundary = 0;
    for (const auto& [e, uses] : edges) {
      const uint64_t a = e.first, b = e.second;
      auto u = [](uint64_t k) { return uint32_t(k >> 32); };
      auto w = [](uint64_t k) { return uint32_t(k & 0xffffffffu); };
      const bool onBoundary = (u(a) == 0 && u(b) == 0) || (w(a) == 0 && w(b) == 0) ||
                              (u(a) + w(a) == n && u(b) + w(b) == n);
      ASSERT_EQ(uses, onBoundary ? 1 : 2) << "level " << level;
      boundary += onBoundary;
    }
    EXPECT_EQ(boundary, 3 * n);
  }
}
