// The host runtime without a device: micromap copies and serialization,
// attaching micromaps to geometry, and the tables for TLAS instances.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "ommx/core/micromap.h"
#include "ommx/runtime/scene_tables.h"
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

// partitionOpaqueTriangles: exactly the triangles whose micromap is opaque
// everywhere move to an opaque driver geometry, whole; the tables map the
// driver's primitives back; the flags that need the driver's help get it.
TEST(Runtime, PartitionMovesTrianglesOpaqueByTheirMicromap) {
  // Micromap triangles: 0 mixed (level 4), 1 opaque everywhere (4-state,
  // level 2), 2 opaque (2-state, level 0: one bit), 3 opaque but for one
  // unknown-opaque micro-triangle (4-state, level 1).
  std::vector<uint8_t> data;
  auto add = [&](uint32_t level, uint32_t format, auto stateOf) {
    const uint32_t offset = uint32_t(data.size());
    data.resize(offset + triangleDataSize(level, format));
    for (uint32_t i = 0; i < microTriangleCount(level); ++i)
      encodeState(data.data(), offset, format, i, stateOf(i));
    return MicromapTriangleKHR{offset, uint16_t(level), uint16_t(format)};
  };
  const MicromapTriangleKHR tris[] = {
      add(4, kFormat4State, [](uint32_t i) { return MicromapState(i % 4); }),
      add(2, kFormat4State, [](uint32_t) { return MicromapState::kOpaque; }),
      add(0, kFormat2State, [](uint32_t) { return MicromapState::kOpaque; }),
      add(1, kFormat4State, [](uint32_t i) {
        return i == 2 ? MicromapState::kUnknownOpaque : MicromapState::kOpaque;
      })};
  const MicromapUsageKHR usage[] = {
      {1, 4, kFormat4State}, {1, 2, kFormat4State}, {1, 0, kFormat2State}, {1, 1, kFormat4State}};
  auto m = Micromap::build({usage, tris, sizeof(MicromapTriangleKHR), data});
  ASSERT_TRUE(m.ok()) << m.message();
  EXPECT_FALSE(m->isEntirelyOpaque(0));
  EXPECT_TRUE(m->isEntirelyOpaque(1));
  EXPECT_TRUE(m->isEntirelyOpaque(2));
  EXPECT_FALSE(m->isEntirelyOpaque(3));

  // Six triangles: micromap triangles 0..3, FULLY_OPAQUE, FULLY_UNKNOWN_OPAQUE.
  const uint16_t indices[] = {0, 1, 2, 3, 0xFFFE, 0xFFFC};
  std::vector<uint32_t> vertexIndices;
  for (uint32_t k = 0; k < 18; ++k) vertexIndices.push_back(100 + 7 * k);
  GeometryDesc g;
  g.primitiveCount = 6;
  g.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeUint16, indices, 2, 0, &*m};
  g.vertexIndices = vertexIndices;
  GeometryDesc plainBoxes;
  plainBoxes.type = GeometryDesc::Type::kAabbs;
  plainBoxes.primitiveCount = 1;
  const GeometryDesc descs[] = {g, plainBoxes};
  auto blas = EmulatedBlas::create(descs, kBuildAllowDisableOpacityMicromaps,
                                   {.partitionOpaqueTriangles = true});
  ASSERT_TRUE(blas.ok()) << blas.message();
  EXPECT_TRUE(blas->partitioned());
  EXPECT_TRUE(blas->opaqueByMicromap());
  const auto& d = blas->driverGeometries();
  ASSERT_EQ(d.size(), 3u);
  EXPECT_EQ(d[0].kind, DriverGeometry::Kind::kPartition);
  EXPECT_EQ(d[1].kind, DriverGeometry::Kind::kPartition);
  EXPECT_EQ(d[2].kind, DriverGeometry::Kind::kPlain);
  EXPECT_EQ(d[0].flags & VK_GEOMETRY_OPAQUE_BIT_KHR, uint32_t(VK_GEOMETRY_OPAQUE_BIT_KHR));
  EXPECT_EQ(d[1].flags & VK_GEOMETRY_OPAQUE_BIT_KHR, 0u);
  EXPECT_EQ(d[0].appPrimitives, (std::vector<uint32_t>{1, 2, 4}));
  EXPECT_EQ(d[1].appPrimitives, (std::vector<uint32_t>{0, 3, 5}));
  for (int k = 0; k < 2; ++k)
    for (size_t t = 0; t < d[k].appPrimitives.size(); ++t)
      for (uint32_t c = 0; c < 3; ++c)
        EXPECT_EQ(d[k].vertexIndices[3 * t + c], vertexIndices[3 * d[k].appPrimitives[t] + c]);
  EXPECT_FALSE(blas->updateOpacityMicromap(0, *g.opacityMicromap).ok());
  std::vector<float> positions(3 * 300);
  for (size_t i = 0; i < positions.size(); ++i) positions[i] = float(i);
  auto gathered = d[0].gatherVertices(positions);
  ASSERT_TRUE(gathered.ok()) << gathered.message();
  ASSERT_EQ(gathered->size(), d[0].vertexIndices.size() * 3);
  for (size_t k = 0; k < d[0].vertexIndices.size(); ++k)
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ((*gathered)[3 * k + c], positions[3 * d[0].vertexIndices[k] + c]);
  EXPECT_NE(d[0].gatherVertices(std::span(positions).first(30)).message().find("is past the 10"),
            std::string::npos);

  // In runs of two triangles: {0 | 1}, {2 | 3}, {4 | 5}, opaque first; every
  // run keeps the application's order.
  auto runs = EmulatedBlas::create(std::span(&g, 1), 0,
                                   {.partitionOpaqueTriangles = true, .partitionRun = 2});
  ASSERT_TRUE(runs.ok()) << runs.message();
  const std::vector<std::vector<uint32_t>> expectedRuns = {{1}, {0}, {2}, {3}, {4}, {5}};
  ASSERT_EQ(runs->driverGeometries().size(), expectedRuns.size());
  for (size_t k = 0; k < expectedRuns.size(); ++k) {
    EXPECT_EQ(runs->driverGeometries()[k].appPrimitives, expectedRuns[k]) << k;
    EXPECT_EQ(bool(runs->driverGeometries()[k].flags & VK_GEOMETRY_OPAQUE_BIT_KHR),
              k == 0 || k == 2 || k == 4)
        << k;
  }
  EXPECT_FALSE(EmulatedBlas::create(std::span(&g, 1), 0,
                                    {.partitionOpaqueTriangles = true, .partitionRun = 0})
                   .ok());

  // Tables: partition records keep the application geometry's fields.
  VkAccelerationStructureInstanceKHR inst[2] = {};
  inst[0].flags = kInstanceForceOpaque;
  inst[1].flags = kInstanceDisableOpacityMicromaps;
  const EmulatedBlas* both[] = {&*blas, &*blas};
  auto t = SceneTables::build(inst, both);
  ASSERT_TRUE(t.ok()) << t.message();
  const auto& w = t->words();
  EXPECT_EQ(w[OMMX_HEADER_FLAGS], OMMX_HEADER_OPAQUE_BY_MICROMAP);
  const uint32_t* rec = &w[OMMX_HEADER_WORDS];
  EXPECT_TRUE(rec[OMMX_INSTANCE_FLAGS] & OMMX_INSTANCE_REMAPS);
  EXPECT_EQ(rec[OMMX_INSTANCE_GEOMETRY_COUNT], 3u);
  for (uint32_t k = 0; k < 2; ++k) {
    const uint32_t r = rec[OMMX_INSTANCE_GEOMETRIES] + k * OMMX_GEOMETRY_WORDS;
    EXPECT_TRUE(w[r + OMMX_GEOMETRY_FLAGS] & OMMX_GEOMETRY_IS_PARTITION);
    EXPECT_TRUE(w[r + OMMX_GEOMETRY_FLAGS] & OMMX_GEOMETRY_HAS_MICROMAP);
    EXPECT_EQ(w[r + OMMX_GEOMETRY_APP_GEOMETRY], 0u);
    EXPECT_EQ(w[r + OMMX_GEOMETRY_PRIMITIVE_COUNT], 6u);
    const uint32_t map = w[r + OMMX_GEOMETRY_PRIMITIVE_MAP];
    ASSERT_EQ(w[map], 3u);
    for (uint32_t i = 0; i < 3; ++i) EXPECT_EQ(w[map + 1 + i], d[k].appPrimitives[i]);
  }
  EXPECT_EQ(t->driverInstances()[0].flags, 0u);  // FORCE_OPAQUE: micromaps decide
  EXPECT_EQ(t->driverInstances()[1].flags, uint32_t(kInstanceForceNoOpaque));  // DISABLE: back

  // Every BLAS must be described once the scene has such geometry.
  const EmulatedBlas* withNull[] = {&*blas, nullptr};
  EXPECT_NE(SceneTables::build(inst, withNull).message().find("instances[1]"), std::string::npos);

  // All triangles opaque: one plain geometry, built opaque. Without the
  // option: plain and non-opaque, as before.
  const uint16_t allOpaque[] = {1, 2, 0xFFFE, 1, 2, 1};
  g.opacityMicromap->indexData = allOpaque;
  auto whole = EmulatedBlas::create(std::span(&g, 1), 0, {.partitionOpaqueTriangles = true});
  ASSERT_TRUE(whole.ok()) << whole.message();
  ASSERT_EQ(whole->driverGeometries().size(), 1u);
  EXPECT_EQ(whole->driverGeometries()[0].kind, DriverGeometry::Kind::kPlain);
  EXPECT_TRUE(whole->driverGeometries()[0].flags & VK_GEOMETRY_OPAQUE_BIT_KHR);
  EXPECT_FALSE(whole->partitioned());
  EXPECT_TRUE(whole->opaqueByMicromap());
  auto off = EmulatedBlas::create(std::span(&g, 1));
  ASSERT_TRUE(off.ok());
  EXPECT_FALSE(off->driverGeometries()[0].flags & VK_GEOMETRY_OPAQUE_BIT_KHR);
  EXPECT_FALSE(off->opaqueByMicromap());

  // Too few vertex indices for an indexed geometry: refused, named.
  g.opacityMicromap->indexData = indices;
  g.vertexIndices = std::span(vertexIndices).first(9);
  auto shortIndices = EmulatedBlas::create(std::span(&g, 1), 0, {.partitionOpaqueTriangles = true});
  EXPECT_NE(shortIndices.message().find("geometries[0].vertexIndices"), std::string::npos)
      << shortIndices.message();
}
