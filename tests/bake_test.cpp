// The baker: conservative 4-state output on random textures and awkward UV
// layouts under every filter and address mode, 2-state resolution, special
// indices, deduplication, levels, budgets, cancellation, bad input.
#include <gtest/gtest.h>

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
        AlphaTest test;
        test.filter = filter;
        test.addressU = address;
        test.addressV =
            address == TextureAddress::kRepeat ? TextureAddress::kMirroredRepeat : address;
        test.compare = compare;
        test.cutoff = 0.3f + 0.4f * std::uniform_real_distribution<float>(0, 1)(rng);
        test.border = 0.75f;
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
