// The baker: conservative 4-state output on random textures and awkward UV
// layouts under every filter and address mode, 2-state resolution, special
// indices, deduplication, levels, budgets, cancellation, bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>

#include "ommx/assets/bake.h"
#include "ommx/core/bird_curve.h"

using namespace ommx;

namespace {

AlphaImage randomImage(std::mt19937& rng, uint32_t w, uint32_t h) {
  AlphaImage img;
  img.width = w, img.height = h;
  std::uniform_real_distribution<float> unit(0, 1);
  for (uint32_t i = 0; i < w * h; ++i) img.alpha.push_back(unit(rng));
  return img;
}

// Every micro-triangle decided opaque (transparent) must pass (fail) the
// alpha test at random points, corners and edge midpoints of it.
uint64_t contradictions(const BakeMesh& mesh, const AlphaTest& test, const BakeResult& r,
                        std::mt19937& rng, uint64_t& checked) {
  auto micromap = r.micromap();
  EXPECT_TRUE(micromap.ok()) << micromap.message();
  std::uniform_real_distribution<double> unit(0, 1);
  uint64_t bad = 0;
  const size_t triangles = r.signedIndices.size();
  for (size_t t = 0; t < triangles; ++t) {
    const uint32_t* idx = mesh.indices32.empty() ? nullptr : &mesh.indices32[3 * t];
    double uv[3][2];
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = idx ? idx[k] : uint32_t(3 * t + k);
      uv[k][0] = mesh.uvs[2 * v], uv[k][1] = mesh.uvs[2 * v + 1];
    }
    const uint32_t level = r.levels[t];
    const uint64_t micro = microTriangleCount(level);
    for (uint32_t m = 0; m < micro; ++m) {
      const int64_t code = r.signedIndices[t];
      const MicromapState state =
          code < 0 ? MicromapState(-1 - code) : micromap->state(uint32_t(code), m);
      if (state != MicromapState::kOpaque && state != MicromapState::kTransparent) continue;
      const auto v = microTriangleVertices(m, level);
      auto check = [&](double b1, double b2) {
        const double u = uv[0][0] + b1 * (uv[1][0] - uv[0][0]) + b2 * (uv[2][0] - uv[0][0]);
        const double w = uv[0][1] + b1 * (uv[1][1] - uv[0][1]) + b2 * (uv[2][1] - uv[0][1]);
        const bool passes = test.passes(sampleAlpha(mesh.mips[test.mipLevel], test, u, w));
        ++checked;
        if (passes != (state == MicromapState::kOpaque)) ++bad;
      };
      for (int k = 0; k < 3; ++k) {
        check(v[k].u, v[k].v);
        check((v[k].u + v[(k + 1) % 3].u) / 2, (v[k].v + v[(k + 1) % 3].v) / 2);
      }
      for (int s = 0; s < 4; ++s) {
        double a = unit(rng), b = unit(rng);
        if (a + b > 1) a = 1 - a, b = 1 - b;
        check(v[0].u + a * (v[1].u - v[0].u) + b * (v[2].u - v[0].u),
              v[0].v + a * (v[1].v - v[0].v) + b * (v[2].v - v[0].v));
      }
    }
  }
  return bad;
}

// An alpha test addressing V as U but for repeat, which V mirrors (so that
// the two axes differ).
AlphaTest alphaTest(TextureFilter filter, TextureAddress address, AlphaCompare compare,
                    float cutoff, float border) {
  AlphaTest test;
  test.filter = filter;
  test.addressU = address;
  test.addressV = address == TextureAddress::kRepeat ? TextureAddress::kMirroredRepeat : address;
  test.compare = compare;
  test.cutoff = cutoff;
  test.border = border;
  return test;
}

}  // namespace

TEST(Bake, ConservativeOnRandomTexturesEveryFilterAndAddressMode) {
  std::mt19937 rng(5);
  uint64_t checked = 0, unknown = 0, micro = 0;
  for (TextureFilter filter : {TextureFilter::kBilinear, TextureFilter::kNearest})
    for (TextureAddress address : {TextureAddress::kClampToEdge, TextureAddress::kRepeat,
                                   TextureAddress::kMirroredRepeat, TextureAddress::kClampToBorder})
      for (AlphaCompare compare : {AlphaCompare::kGreater, AlphaCompare::kGreaterEqual,
                                   AlphaCompare::kLess, AlphaCompare::kLessEqual}) {
        const AlphaImage image = randomImage(rng, 4 + rng() % 13, 4 + rng() % 13);
        // UV layouts: inside [0,1], far outside, tiny, degenerate (a line and
        // a point), mirrored (clockwise), huge.
        std::vector<float> uvs = {0.1f,  0.1f,  0.9f,    0.2f,  0.3f,  0.8f,     // plain
                                  -1.3f, 0.4f,  2.2f,    -0.7f, 0.5f,  1.9f,     // outside [0,1]
                                  0.5f,  0.5f,  0.5001f, 0.5f,  0.5f,  0.5001f,  // tiny
                                  0.2f,  0.2f,  0.8f,    0.8f,  0.5f,  0.5f,  // degenerate: a line
                                  0.3f,  0.6f,  0.3f,    0.6f,  0.3f,  0.6f,  // degenerate: a point
                                  0.9f,  0.1f,  0.1f,    0.1f,  0.5f,  0.9f,  // mirrored winding
                                  -3.0f, -3.0f, 4.0f,    -3.0f, -3.0f, 4.0f};  // huge
        std::uniform_real_distribution<float> wide(-1.5f, 2.5f);
        for (int k = 0; k < 6 * 4; ++k) uvs.push_back(wide(rng));
        const AlphaTest test =
            alphaTest(filter, address, compare,
                      0.3f + 0.4f * std::uniform_real_distribution<float>(0, 1)(rng), 0.75f);
        BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
        BakeOptions options;
        options.subdivisionLevel = 4;
        options.threads = 2;
        auto r = bakeOpacityMicromap(mesh, test, options);
        ASSERT_TRUE(r.ok()) << r.message();
        EXPECT_EQ(contradictions(mesh, test, *r, rng, checked), 0u)
            << "filter " << int(filter) << " address " << int(address) << " compare "
            << int(compare);
        unknown += r->stats.perState[2] + r->stats.perState[3];
        micro += r->stats.microTriangles;
      }
  EXPECT_GT(checked, 500000u);
  EXPECT_LT(unknown, micro / 2) << "the bake decides most micro-triangles";
}

TEST(Bake, UniformTexturesBecomeSpecialIndices) {
  AlphaImage opaque{2, 2, {1, 1, 1, 1}}, clear{2, 2, {0, 0, 0, 0}};
  const std::vector<float> uvs = {0, 0, 1, 0, 0, 1, 1, 0, 1, 1, 0, 1};
  for (const AlphaImage* img : {&opaque, &clear}) {
    BakeMesh mesh{uvs, {}, {}, std::span(img, 1)};
    auto r = bakeOpacityMicromap(mesh, AlphaTest{}, {});
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r->stats.specialTriangles, 2u);
    EXPECT_TRUE(r->triangles.empty());
    for (int64_t i : r->signedIndices)
      EXPECT_EQ(i, img == &opaque ? -2 : -1);  // FULLY_OPAQUE / FULLY_TRANSPARENT
    EXPECT_EQ(r->indexType, kIndexTypeUint8);
    EXPECT_EQ(r->indices[0], img == &opaque ? 0xFE : 0xFF);
  }
}

TEST(Bake, TwoStateResolvesUnknownsByTheRule) {
  std::mt19937 rng(6);
  const AlphaImage image = randomImage(rng, 8, 8);
  const std::vector<float> uvs = {0.05f, 0.05f, 0.95f, 0.1f, 0.2f, 0.9f};
  BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
  AlphaTest test;
  BakeOptions four;
  four.subdivisionLevel = 3;
  auto r4 = bakeOpacityMicromap(mesh, test, four);
  ASSERT_TRUE(r4.ok());
  ASSERT_GT(r4->stats.perState[2] + r4->stats.perState[3], 0u) << "the case needs unknowns";
  auto m4 = r4->micromap();
  for (UnknownResolution rule : {UnknownResolution::kOpaque, UnknownResolution::kTransparent,
                                 UnknownResolution::kMajority}) {
    BakeOptions two = four;
    two.format = kFormat2State;
    two.resolve2State = rule;
    auto r2 = bakeOpacityMicromap(mesh, test, two);
    ASSERT_TRUE(r2.ok());
    auto m2 = r2->micromap();
    ASSERT_TRUE(m2.ok());
    for (uint32_t i = 0; i < 64; ++i) {
      const MicromapState s4 = m4->state(0, i), s2 = m2->state(0, uint32_t(i));
      if (s4 == MicromapState::kOpaque || s4 == MicromapState::kTransparent) {
        EXPECT_EQ(s2, s4);
      } else if (rule == UnknownResolution::kOpaque) {
        EXPECT_EQ(s2, MicromapState::kOpaque);
      } else if (rule == UnknownResolution::kTransparent) {
        EXPECT_EQ(s2, MicromapState::kTransparent);
      } else {  // majority: the side the unknown leaned to
        EXPECT_EQ(s2, s4 == MicromapState::kUnknownOpaque ? MicromapState::kOpaque
                                                          : MicromapState::kTransparent);
      }
    }
  }
}

TEST(Bake, DeduplicatesUvsAndStates) {
  std::mt19937 rng(7);
  const AlphaImage image = randomImage(rng, 8, 8);
  // Triangle 1 repeats triangle 0's UVs; triangle 2 is a copy shifted by a
  // whole texture period under repeat addressing (same states, other UVs;
  // dyadic UVs so the shift is exact in float).
  const std::vector<float> uvs = {0.125f, 0.125f, 0.875f, 0.25f, 0.375f, 0.75f,
                                  0.125f, 0.125f, 0.875f, 0.25f, 0.375f, 0.75f,
                                  1.125f, 0.125f, 1.875f, 0.25f, 1.375f, 0.75f};
  AlphaTest test;
  test.filter = TextureFilter::kNearest;
  test.addressU = test.addressV = TextureAddress::kRepeat;
  BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
  auto r = bakeOpacityMicromap(mesh, test, {});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->stats.uvDuplicates, 1u);
  EXPECT_EQ(r->stats.stateDuplicates, 1u);
  EXPECT_EQ(r->stats.uniqueMicromapTriangles, 1u);
  EXPECT_EQ(r->signedIndices[0], r->signedIndices[1]);
  EXPECT_EQ(r->signedIndices[0], r->signedIndices[2]);
}

TEST(Bake, AutomaticLevelsAndBudget) {
  std::mt19937 rng(8);
  const AlphaImage image = randomImage(rng, 256, 256);
  // A big triangle (half the texture) and a small one (a few texels).
  const std::vector<float> uvs = {0, 0, 1, 0, 0, 1, 0.5f, 0.5f, 0.52f, 0.5f, 0.5f, 0.52f};
  BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
  BakeOptions o;
  o.automaticLevel = true;
  o.maxSubdivisionLevel = 8;
  o.specialIndices = false;
  auto r = bakeOpacityMicromap(mesh, AlphaTest{}, o);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->levels[0], 8u);  // 32768 texels want level 8 (65536 micro-triangles)
  EXPECT_EQ(r->levels[1], 2u);  // ~13 texels want level 2
  o.memoryBudget = 2000;
  auto b = bakeOpacityMicromap(mesh, AlphaTest{}, o);
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_LE(b->stats.dataBytes, 2000u);
  EXPECT_LT(b->levels[0], 8u);
  uint64_t checked = 0;
  EXPECT_EQ(contradictions(mesh, AlphaTest{}, *b, rng, checked), 0u);
  o.memoryBudget = 1;
  auto impossible = bakeOpacityMicromap(mesh, AlphaTest{}, o);
  ASSERT_FALSE(impossible.ok());
  EXPECT_NE(impossible.message().find("memory budget of 1 bytes"), std::string::npos)
      << impossible.message();
}

TEST(Bake, ReportsProgressAndCancels) {
  std::mt19937 rng(9);
  const AlphaImage image = randomImage(rng, 512, 512);
  std::vector<float> uvs;
  for (int i = 0; i < 3000; ++i) {
    const float x = (i % 60) / 60.0f, y = (i / 60) / 50.0f;
    uvs.insert(uvs.end(), {x, y, x + 0.016f, y, x, y + 0.02f});
  }
  BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
  BakeOptions o;
  o.subdivisionLevel = 7;
  o.threads = 1;
  int calls = 0;
  o.progress = [&](const BakeProgress& p) {
    EXPECT_EQ(p.triangleCount, 3000u);
    return ++calls < 2;  // cancel on the second report
  };
  auto r = bakeOpacityMicromap(mesh, AlphaTest{}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message(), "bake: cancelled");
  EXPECT_GE(calls, 2);
}

TEST(Bake, RejectsBadInput) {
  AlphaImage image{2, 2, {0, 1, 1, 0}};
  const std::vector<float> uvs = {0, 0, 1, 0, 0, 1};
  const std::vector<uint32_t> bad = {0, 1, 5};
  BakeMesh mesh{uvs, bad, {}, std::span(&image, 1)};
  auto r = bakeOpacityMicromap(mesh, AlphaTest{}, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message(), "bake: index 2 = 5 is past the 3 vertices");
  BakeMesh ok{uvs, {}, {}, std::span(&image, 1)};
  AlphaTest mip;
  mip.mipLevel = 2;
  EXPECT_NE(bakeOpacityMicromap(ok, mip, {})
                .message()
                .find("samples mip level 2 but the texture has 1 levels"),
            std::string::npos);
  BakeOptions deep;
  deep.subdivisionLevel = 13;
  EXPECT_NE(bakeOpacityMicromap(ok, AlphaTest{}, deep).message().find("level 13"),
            std::string::npos);
  const std::vector<float> nan = {0, 0, 1, 0, 0, std::nanf("")};
  BakeMesh nanMesh{nan, {}, {}, std::span(&image, 1)};
  EXPECT_EQ(bakeOpacityMicromap(nanMesh, AlphaTest{}, {}).message(),
            "bake: UV of vertex 2 is not finite");
}

namespace {

// An independent, slow reference for the exact 4-state answer: the extremes
// of the filtered alpha over a micro-triangle from every texel cell it
// touches (clipped, vertices and the turning points along the clipped
// edges), then the same cutoff-and-margin rule. Taps are read through
// sampleAlpha with nearest filtering at texel centres, so addressing is the
// library's public behaviour, not its internals.
struct Reference {
  const AlphaImage& image;
  AlphaTest test;
  AlphaTest nearest;
  int w, h;

  Reference(const AlphaImage& img, const AlphaTest& t) : image(img), test(t), nearest(t) {
    nearest.filter = TextureFilter::kNearest;
    w = int(img.width), h = int(img.height);
  }
  double tap(int x, int y) const {
    return sampleAlpha(image, nearest, (x + 0.5) / w, (y + 0.5) / h);
  }

  // 1 pass, 0 fail, -1 mixed.
  int verdict(double lo, double hi) const {
    const double c = test.cutoff, m = test.margin;
    switch (test.compare) {
      case AlphaCompare::kGreater:
        return lo > c + m ? 1 : hi <= c - m ? 0 : -1;
      case AlphaCompare::kGreaterEqual:
        return lo >= c + m ? 1 : hi < c - m ? 0 : -1;
      case AlphaCompare::kLess:
        return hi < c - m ? 1 : lo >= c + m ? 0 : -1;
      case AlphaCompare::kLessEqual:
        return hi <= c - m ? 1 : lo > c + m ? 0 : -1;
    }
    return -1;
  }

  // `eps` widens every cell by that many texels: nearest filtering jumps at
  // cell edges, and a micro-triangle corner computed a rounding error away
  // from an edge may be on either side of it.
  int classify(const double uv[3][2], double eps = 0) const {
    const bool bilinear = test.filter == TextureFilter::kBilinear;
    const double shift = bilinear ? 0.5 : 0.0;
    double g[3][2];
    for (int k = 0; k < 3; ++k) g[k][0] = uv[k][0] * w - shift, g[k][1] = uv[k][1] * h - shift;
    double lo = INFINITY, hi = -INFINITY;
    auto add = [&](double a) { lo = std::min(lo, a), hi = std::max(hi, a); };
    const int x0 = int(std::floor(std::min({g[0][0], g[1][0], g[2][0]}) - eps));
    const int x1 = int(std::floor(std::max({g[0][0], g[1][0], g[2][0]}) + eps));
    const int y0 = int(std::floor(std::min({g[0][1], g[1][1], g[2][1]}) - eps));
    const int y1 = int(std::floor(std::max({g[0][1], g[1][1], g[2][1]}) + eps));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        // Clip the triangle to the cell [x, x+1] x [y, y+1].
        std::vector<std::array<double, 2>> poly = {
            {g[0][0], g[0][1]}, {g[1][0], g[1][1]}, {g[2][0], g[2][1]}};
        for (int e = 0; e < 4 && !poly.empty(); ++e) {
          const int axis = e / 2;
          const double k =
              axis == 0 ? (e == 0 ? x - eps : x + 1 + eps) : (e == 2 ? y - eps : y + 1 + eps);
          auto inside = [&](const std::array<double, 2>& p) {
            return e % 2 == 0 ? p[axis] >= k : p[axis] <= k;
          };
          std::vector<std::array<double, 2>> out;
          for (size_t i = 0; i < poly.size(); ++i) {
            const auto& p = poly[i];
            const auto& q = poly[(i + 1) % poly.size()];
            if (inside(p)) out.push_back(p);
            if (inside(p) != inside(q)) {
              const double t = (k - p[axis]) / (q[axis] - p[axis]);
              std::array<double, 2> c = {p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])};
              c[axis] = k;
              out.push_back(c);
            }
          }
          poly = out;
        }
        if (poly.empty()) continue;
        if (!bilinear) {
          add(tap(x, y));
          continue;
        }
        const double a = tap(x, y), b = tap(x + 1, y), c = tap(x, y + 1), d = tap(x + 1, y + 1);
        auto f = [&](double s, double t) {
          return a * (1 - s) * (1 - t) + b * s * (1 - t) + c * (1 - s) * t + d * s * t;
        };
        for (size_t i = 0; i < poly.size(); ++i) {
          const auto& p = poly[i];
          const auto& q = poly[(i + 1) % poly.size()];
          const double s0 = p[0] - x, t0 = p[1] - y, ds = q[0] - p[0], dt = q[1] - p[1];
          add(f(s0, t0));
          // Along the edge f is quadratic in lambda; its turning point.
          const double qa = (a - b - c + d) * ds * dt;
          if (qa != 0) {
            const double lin = (b - a) * ds + (c - a) * dt + (a - b - c + d) * (s0 * dt + t0 * ds);
            const double lambda = -lin / (2 * qa);
            if (lambda > 0 && lambda < 1) add(f(s0 + lambda * ds, t0 + lambda * dt));
          }
        }
      }
    return verdict(lo, hi);
  }
};

}  // namespace

// The fast paths (stopping at the first witness, exact decisions above the
// leaves, split leaves, tap tables) must give exactly the exact answer: every
// known state the reference's, every unknown one the reference finds mixed.
// Micro-triangles range from many texels (level 1) to a fraction of one
// (level 7), across a texture period edge, with every address mode.
TEST(Bake, EqualsAnExactReferenceFromTexelDenseToCoarse) {
  std::mt19937 rng(13);
  // Smooth-ish random alpha (so the cutoff curves run through cells) on an
  // odd-sized texture.
  AlphaImage image;
  image.width = 19, image.height = 11;
  std::uniform_real_distribution<float> unit(0, 1);
  for (uint32_t i = 0; i < image.width * image.height; ++i) image.alpha.push_back(unit(rng));
  const std::vector<float> uvs = {0.1f,  0.05f, 1.9f,  0.3f,  0.4f,  1.7f,   // two periods
                                  -0.6f, -0.4f, 0.35f, -0.5f, -0.2f, 0.45f,  // across 0
                                  0.9f,  0.95f, 1.08f, 0.93f, 1.0f,  1.1f};  // across 1, small
  uint64_t compared = 0, unknowns = 0, edgeCases = 0;
  for (TextureFilter filter : {TextureFilter::kBilinear, TextureFilter::kNearest})
    for (TextureAddress address : {TextureAddress::kClampToEdge, TextureAddress::kRepeat,
                                   TextureAddress::kMirroredRepeat, TextureAddress::kClampToBorder})
      for (AlphaCompare compare : {AlphaCompare::kGreater, AlphaCompare::kLessEqual})
        for (uint32_t level : {1u, 4u, 7u}) {
          const AlphaTest test = alphaTest(filter, address, compare, 0.45f, 0.8f);
          BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
          BakeOptions options;
          options.subdivisionLevel = level;
          options.threads = 2;
          auto r = bakeOpacityMicromap(mesh, test, options);
          ASSERT_TRUE(r.ok()) << r.message();
          auto micromap = r->micromap();
          ASSERT_TRUE(micromap.ok());
          const Reference ref(image, test);
          for (uint32_t t = 0; t < 3; ++t)
            for (uint32_t m = 0; m < microTriangleCount(level); ++m) {
              const int64_t code = r->signedIndices[t];
              const MicromapState s =
                  code < 0 ? MicromapState(-1 - code) : micromap->state(uint32_t(code), m);
              const auto b = microTriangleVertices(m, level);
              double uv[3][2];
              for (int k = 0; k < 3; ++k)
                for (int c = 0; c < 2; ++c) {
                  // In double throughout: a float difference of UVs is off by
                  // a tenth of a texel's millionth, enough to cross an edge.
                  const double a = uvs[6 * t + c], p = uvs[6 * t + 2 + c], q = uvs[6 * t + 4 + c];
                  uv[k][c] = a + b[k].u * (p - a) + b[k].v * (q - a);
                }
              const int expected = ref.classify(uv);
              const int got = s == MicromapState::kOpaque        ? 1
                              : s == MicromapState::kTransparent ? 0
                                                                 : -1;
              // Unknown where the reference decides: only at a cell edge
              // within rounding (nearest filtering).
              if (got < 0 && expected >= 0 && filter == TextureFilter::kNearest &&
                  ref.classify(uv, 1e-9) < 0) {
                ++edgeCases;
                ++compared;
                ++unknowns;
                continue;
              }
              ASSERT_EQ(got, expected)
                  << "filter " << int(filter) << " address " << int(address) << " compare "
                  << int(compare) << " level " << level << " triangle " << t << " micro " << m;
              ++compared;
              unknowns += got < 0;
            }
        }
  EXPECT_GT(compared, 300000u);
  EXPECT_LT(edgeCases, unknowns / 100) << "rounding at cell edges is rare";
  EXPECT_GT(unknowns, compared / 50) << "the case needs cutoff crossings";
  EXPECT_LT(unknowns, compared / 2);
}

// Automatic levels with redistribution: no more bytes than the footprint
// rule, no more unknown area, the states still conservative; and lowering
// levels after baking (exact reduction) gives the same states as baking at
// the lower level directly.
TEST(Bake, RedistributedLevelsBeatTheFootprintRuleAtTheSameBytes) {
  std::mt19937 rng(14);
  AlphaImage image;
  image.width = 64, image.height = 32;
  // A soft disc per period: boundaries through some triangles, not others.
  for (uint32_t y = 0; y < image.height; ++y)
    for (uint32_t x = 0; x < image.width; ++x) {
      const double u = (x + 0.5) / image.width - 0.5, v = (y + 0.5) / image.height - 0.5;
      image.alpha.push_back(float(std::clamp(0.5 + (0.3 - std::hypot(u, v)) * 8, 0.0, 1.0)));
    }
  std::vector<float> uvs;
  std::uniform_real_distribution<float> pos(-1.5f, 2.5f), size(0.05f, 0.8f);
  for (int k = 0; k < 40; ++k) {
    const float x = pos(rng), y = pos(rng), s = size(rng);
    uvs.insert(uvs.end(), {x, y, x + s, y + 0.2f * s, x + 0.3f * s, y + s});
  }
  AlphaTest test;
  test.addressU = TextureAddress::kRepeat;
  test.addressV = TextureAddress::kMirroredRepeat;
  BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
  BakeOptions fp;
  fp.automaticLevel = true;
  fp.texelsPerMicroTriangle = 0.5f;
  fp.threads = 2;
  BakeOptions redistributed = fp;
  redistributed.redistribute = true;
  auto a = bakeOpacityMicromap(mesh, test, fp);
  auto b = bakeOpacityMicromap(mesh, test, redistributed);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LE(b->stats.dataBytes, a->stats.dataBytes);
  auto unknownArea = [](const BakeResult& r) {
    auto m = r.micromap();
    double sum = 0;
    for (size_t t = 0; t < r.signedIndices.size(); ++t) {
      const int64_t i = r.signedIndices[t];
      if (i < 0) {
        sum += i <= -3;
        continue;
      }
      const uint64_t n = microTriangleCount(r.levels[t]);
      uint64_t u = 0;
      for (uint32_t k = 0; k < n; ++k) {
        const MicromapState s = m->state(uint32_t(i), k);
        u += s == MicromapState::kUnknownOpaque || s == MicromapState::kUnknownTransparent;
      }
      sum += double(u) / double(n);
    }
    return sum;
  };
  EXPECT_LT(unknownArea(*b), unknownArea(*a));
  bool someLowered = false, someRaised = false;
  for (size_t t = 0; t < a->levels.size(); ++t)
    someLowered |= b->levels[t]<a->levels[t], someRaised |= b->levels[t]> a->levels[t];
  EXPECT_TRUE(someLowered && someRaised) << "bytes move between triangles";
  uint64_t checked = 0;
  EXPECT_EQ(contradictions(mesh, test, *b, rng, checked), 0u);
  // Each triangle baked directly at the level redistribution chose: the
  // same states (reduction is exact, leans included).
  auto direct = b->micromap();
  ASSERT_TRUE(direct.ok());
  for (size_t t = 0; t < b->levels.size(); ++t) {
    const std::vector<float> one(uvs.begin() + 6 * t, uvs.begin() + 6 * t + 6);
    BakeMesh single{one, {}, {}, std::span(&image, 1)};
    BakeOptions fixed;
    fixed.subdivisionLevel = b->levels[t];
    auto s = bakeOpacityMicromap(single, test, fixed);
    ASSERT_TRUE(s.ok());
    auto sm = s->micromap();
    for (uint32_t k = 0; k < microTriangleCount(b->levels[t]); ++k) {
      const int64_t bi = b->signedIndices[t], si = s->signedIndices[0];
      const MicromapState want = si < 0 ? MicromapState(-1 - si) : sm->state(uint32_t(si), k);
      const MicromapState got = bi < 0 ? MicromapState(-1 - bi) : direct->state(uint32_t(bi), k);
      ASSERT_EQ(int(got), int(want)) << "triangle " << t << " micro " << k;
    }
  }
}

// Grid coordinates are ints inside the baker: UVs beyond 2^30 texels are an
// error naming the vertex, not undefined behaviour.
TEST(Bake, RejectsUvsBeyondTheGridRange) {
  AlphaImage image{4, 4, std::vector<float>(16, 0.5f)};
  const std::vector<float> uvs = {0, 0, 1, 0, 0, 3e8f};
  BakeMesh mesh{uvs, {}, {}, std::span(&image, 1)};
  const auto r = bakeOpacityMicromap(mesh, AlphaTest{}, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("UV of vertex 2 is 300000000"), std::string::npos) << r.message();
}
