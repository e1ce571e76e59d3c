// The host runtime without a device: micromap copies and serialization,
// attaching micromaps to geometry, and the tables for TLAS instances.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "ommx/micromap.h"
#include "ommx/scene_tables.h"
#include "ommx/table_layout.h"

using namespace ommx;

namespace {

Micromap smallMicromap(bool lossy = false) {
  const MicromapUsageKHR usage[] = {{2, 1, kFormat4State}, {1, 3, kFormat2State}};
  const MicromapTriangleKHR tris[] = {
      {0, 1, kFormat4State}, {1, 1, kFormat4State}, {2, 3, kFormat2State}};
  std::vector<uint8_t> data = {0xE4, 0x1B, 1, 2, 3, 4, 5, 6, 7, 8};
  auto m = Micromap::build({usage, tris, 8, data, lossy});
  EXPECT_TRUE(m.ok()) << m.message();
  return std::move(*m);
}

}  // namespace

TEST(Runtime, CloneCompactAndSizes) {
  const Micromap m = smallMicromap();
  EXPECT_EQ(m.compactedSize(), m.size());
  const Micromap c = m.compact();
  EXPECT_EQ(c.size(), m.size());
  for (uint32_t i = 0; i < 4; ++i) EXPECT_EQ(c.state(0, i), m.state(0, i));
  EXPECT_EQ(m.clone().triangleCount(), 3u);
}

TEST(Runtime, SerializeRoundTripAndCompatibility) {
  const Micromap m = smallMicromap(true);
  const std::vector<uint8_t> bytes = m.serialize();
  EXPECT_EQ(bytes.size(), m.serializedSize());
  EXPECT_EQ(micromapCompatibility(bytes.data()), MicromapCompatibility::kCompatible);
  auto back = Micromap::deserialize(bytes);
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_TRUE(back->lossy());
  ASSERT_EQ(back->triangleCount(), m.triangleCount());
  for (uint32_t t = 0; t < m.triangleCount(); ++t)
    for (uint32_t i = 0; i < microTriangleCount(m.triangles()[t].subdivisionLevel); ++i)
      ASSERT_EQ(back->state(t, i), m.state(t, i));

  auto foreign = bytes;
  foreign[3] ^= 0xFF;  // another driver's UUID
  EXPECT_EQ(micromapCompatibility(foreign.data()), MicromapCompatibility::kIncompatible);
  auto refused = Micromap::deserialize(foreign);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("INCOMPATIBLE"), std::string::npos) << refused.message();

  auto truncated = std::span(bytes).first(bytes.size() - 1);
  auto t = Micromap::deserialize(truncated);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.message().find("are given"), std::string::npos) << t.message();

  auto corrupt = bytes;
  corrupt[32 + 16 + 24 + 12 * 2 + 4] = 9;  // first triangle record's level -> 9 (histogram says 1)
  auto c = Micromap::deserialize(corrupt);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.message().find("serialized micromap: "), std::string::npos) << c.message();
}

TEST(Runtime, AttachingValidatesIndices) {
  const Micromap m = smallMicromap();
  const uint16_t indices[] = {0, 2, 0xFFFE, 3};  // the last is past the 3 triangles
  GeometryDesc g;
  g.primitiveCount = 4;
  g.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeUint16, indices, 2, 0, &m};
  auto bad = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.message(),
            "geometries[0].opacityMicromap: the index of triangle 3 is 3 (+ baseTriangle 0), past "
            "the micromap's 3 "
            "triangles");
  g.primitiveCount = 3;
  g.opacityMicromap->baseTriangle = 1;
  auto based = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_FALSE(based.ok());
  EXPECT_NE(based.message().find("the index of triangle 1 is 2 (+ baseTriangle 1)"),
            std::string::npos);
  g.opacityMicromap->baseTriangle = 0;
  auto ok = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_TRUE(ok.ok()) << ok.message();
  EXPECT_EQ(ok->driverGeometryFlags(0) & VK_GEOMETRY_OPAQUE_BIT_KHR, 0u);

  g.opacityMicromap->micromap = nullptr;
  auto nullMap = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_FALSE(nullMap.ok());
  EXPECT_NE(nullMap.message().find("micromap is null but the index of triangle 0 is 0"),
            std::string::npos);

  g.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeUint16, indices, 3, 0, &m};
  auto stride = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_FALSE(stride.ok());
  EXPECT_NE(stride.message().find("indexStride 3 is not a non-zero multiple of the index size 2"),
            std::string::npos);

  GeometryDesc boxes;
  boxes.type = GeometryDesc::Type::kAabbs;
  boxes.primitiveCount = 1;
  boxes.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeNone, nullptr, 0, 0, &m};
  auto aabb = EmulatedBlas::create(std::span(&boxes, 1));
  ASSERT_FALSE(aabb.ok());
  EXPECT_NE(aabb.message().find("only be attached to triangle geometry"), std::string::npos);
}

TEST(Runtime, MicromapUpdateNeedsTheBuildFlag) {
  const Micromap a = smallMicromap(), b = smallMicromap(true);
  GeometryDesc g;
  g.primitiveCount = 1;
  g.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeNone, nullptr, 0, 0, &a};
  auto fixed = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_TRUE(fixed.ok());
  auto refused = fixed->updateOpacityMicromap(0, {kIndexTypeNone, nullptr, 0, 1, &b});
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("ALLOW_OPACITY_MICROMAP_UPDATE"), std::string::npos);
  auto updatable = EmulatedBlas::create(std::span(&g, 1), kBuildAllowOpacityMicromapUpdate);
  ASSERT_TRUE(updatable.ok());
  ASSERT_TRUE(updatable->updateOpacityMicromap(0, {kIndexTypeNone, nullptr, 0, 1, &b}).ok());
  EXPECT_EQ(updatable->geometries()[0].micromap, &b);
  EXPECT_EQ(updatable->geometries()[0].baseTriangle, 1u);
}

TEST(Runtime, TablesAndDriverInstances) {
  const Micromap m = smallMicromap();
  GeometryDesc g[2];
  g[0].primitiveCount = 1;
  g[0].flags = VK_GEOMETRY_OPAQUE_BIT_KHR;
  g[0].opacityMicromap = TrianglesOpacityMicromap{kIndexTypeNone, nullptr, 0, 2, &m};
  g[1].primitiveCount = 2;
  g[1].flags = VK_GEOMETRY_OPAQUE_BIT_KHR;
  auto withMap = EmulatedBlas::create(g, kBuildAllowDisableOpacityMicromaps);
  auto plain = EmulatedBlas::create(std::span(&g[1], 1));
  ASSERT_TRUE(withMap.ok() && plain.ok());
  EXPECT_EQ(withMap->driverGeometryFlags(0), 0u);  // micromap geometry goes non-opaque
  EXPECT_EQ(withMap->driverGeometryFlags(1), uint32_t(VK_GEOMETRY_OPAQUE_BIT_KHR));

  VkAccelerationStructureInstanceKHR inst[3]{};
  inst[0].flags = kInstanceForceOpaque | kInstanceForceOpacityMicromap2State;
  inst[1].flags = kInstanceForceOpaque | kInstanceDisableOpacityMicromaps;
  inst[2].flags = kInstanceForceOpaque | kInstanceTriangleFlipFacing;
  const EmulatedBlas* blases[] = {&*withMap, &*withMap, &*plain};
  auto t = SceneTables::build(inst, blases);
  ASSERT_TRUE(t.ok()) << t.message();
  // The driver never sees 0x10/0x20, nor FORCE_OPAQUE where micromaps decide.
  EXPECT_EQ(t->driverInstances()[0].flags, 0u);
  EXPECT_EQ(t->driverInstances()[1].flags, 0u);
  EXPECT_EQ(t->driverInstances()[2].flags,
            uint32_t(kInstanceForceOpaque | kInstanceTriangleFlipFacing));
  const auto& w = t->words();
  EXPECT_EQ(w[OMMX_HEADER_MAGIC], OMMX_TABLE_MAGIC);
  EXPECT_EQ(w[OMMX_HEADER_INSTANCE_COUNT], 3u);
  EXPECT_EQ(w[OMMX_HEADER_GEOMETRY_COUNT], 2u);  // one BLAS with micromaps, stored once
  const uint32_t* rec0 = &w[OMMX_HEADER_WORDS];
  EXPECT_EQ(rec0[OMMX_INSTANCE_FLAGS], inst[0].flags | OMMX_INSTANCE_NEEDS_LOOKUP);
  EXPECT_EQ(rec0[OMMX_INSTANCE_GEOMETRY_COUNT], 2u);
  EXPECT_EQ(w[OMMX_HEADER_WORDS + 2 * OMMX_INSTANCE_WORDS + OMMX_INSTANCE_FLAGS],
            inst[2].flags);  // no lookup
  const uint32_t geo = rec0[OMMX_INSTANCE_GEOMETRIES];
  EXPECT_EQ(w[geo + OMMX_GEOMETRY_FLAGS], OMMX_GEOMETRY_OPAQUE | OMMX_GEOMETRY_HAS_MICROMAP);
  EXPECT_EQ(w[geo + OMMX_GEOMETRY_BASE_TRIANGLE], 2u);
  const uint32_t records = w[geo + OMMX_GEOMETRY_MICROMAP];
  EXPECT_EQ(w[records + 2 * OMMX_TRIANGLE_WORDS + OMMX_TRIANGLE_LEVEL_FORMAT],
            3u | uint32_t(kFormat2State) << 16);
  EXPECT_EQ(w[geo + OMMX_GEOMETRY_WORDS + OMMX_GEOMETRY_FLAGS], OMMX_GEOMETRY_OPAQUE);
  EXPECT_EQ(w[OMMX_HEADER_TOTAL_WORDS], w.size());
}

TEST(Runtime, DisableNeedsAllowDisable) {
  const Micromap m = smallMicromap();
  GeometryDesc g;
  g.primitiveCount = 1;
  g.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeNone, nullptr, 0, 0, &m};
  auto blas = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_TRUE(blas.ok());
  VkAccelerationStructureInstanceKHR inst{};
  inst.flags = kInstanceDisableOpacityMicromaps;
  const EmulatedBlas* b = &*blas;
  auto t = SceneTables::build(std::span(&inst, 1), std::span(&b, 1));
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.message(),
            "instances[0]: DISABLE_OPACITY_MICROMAPS needs a BLAS built with "
            "ALLOW_DISABLE_OPACITY_MICROMAPS");
}

// Split micromap geometry: the opaque pieces cover exactly the opaque
// micro-triangles, the unknown pieces exactly the unknown ones, and nothing
// covers the transparent ones; each piece record names its triangle.
TEST(Runtime, SplitGeometryPiecesCoverTheirStates) {
  std::vector<uint8_t> data(triangleDataSize(4, kFormat4State));
  uint32_t seed = 3;
  for (uint32_t i = 0; i < 256; ++i) {
    seed = seed * 1664525u + 1013904223u;
    // Runs of equal states, so that merging has something to merge.
    encodeState(data.data(), 0, kFormat4State, i,
                MicromapState((seed >> 28) % 4 == 0 ? (i / 16) % 4 : (i / 64) % 4));
  }
  const MicromapUsageKHR usage{1, 4, kFormat4State};
  const MicromapTriangleKHR tri{0, 4, kFormat4State};
  auto m = Micromap::build({std::span(&usage, 1), &tri, 8, data});
  ASSERT_TRUE(m.ok());
  const float positions[] = {0, 0, 0, 2, 0, 0, 0, 2, 0, 5, 5, 1, 7, 5, 1, 5, 7, 1};
  const uint16_t indices[] = {0, 0xFFFE};  // triangle 1: FULLY_OPAQUE
  GeometryDesc g;
  g.primitiveCount = 2;
  g.positions = positions;
  g.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeUint16, indices, 2, 0, &*m};
  auto blas = EmulatedBlas::create(std::span(&g, 1), 0, {.splitMicromapGeometry = true});
  ASSERT_TRUE(blas.ok()) << blas.message();
  const auto& d = blas->driverGeometries();
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].kind, DriverGeometry::Kind::kOpaquePieces);
  EXPECT_EQ(d[0].flags & VK_GEOMETRY_OPAQUE_BIT_KHR, uint32_t(VK_GEOMETRY_OPAQUE_BIT_KHR));
  EXPECT_EQ(d[1].flags & VK_GEOMETRY_OPAQUE_BIT_KHR, 0u);
  double expected[4] = {};
  for (uint32_t i = 0; i < 256; ++i)
    expected[uint32_t(m->state(0, i))] += 2.0 / 256;  // triangle 0 has area 2
  double area[2] = {}, unknownArea = 0, opaqueTriangle1 = 0;
  size_t pieces = 0;
  for (int k = 0; k < 2; ++k)
    for (uint32_t p = 0; p < d[k].primitiveCount(); ++p, ++pieces) {
      const float* v = &d[k].positions[9 * p];
      const double a = std::fabs((v[3] - v[0]) * (v[7] - v[1]) - (v[6] - v[0]) * (v[4] - v[1])) / 2;
      const uint32_t appPrimitive = d[k].pieces[2 * p], state = d[k].pieces[2 * p + 1] >> 29;
      EXPECT_EQ(state == uint32_t(MicromapState::kOpaque), k == 0);
      if (appPrimitive == 1) {
        opaqueTriangle1 += a;
        continue;
      }
      area[k] += a;
      if (k == 1) unknownArea += a;
    }
  EXPECT_NEAR(area[0], expected[1], 1e-5);
  EXPECT_NEAR(unknownArea, expected[2] + expected[3], 1e-5);
  EXPECT_NEAR(opaqueTriangle1, 2.0, 1e-5);  // the special index: the whole triangle, one piece
  EXPECT_LT(pieces, 256u) << "uniform sub-triangles are merged";
  EXPECT_GT(expected[0], 0.0);  // transparent area exists and is left out
}
