#include "ommx/core/micromap.h"

#include <gtest/gtest.h>

#include <cstring>
#include <vector>

using namespace ommx;

namespace {

// Build inputs laid out like an application would: records at a stride.
struct Inputs {
  std::vector<MicromapUsageKHR> usage;
  std::vector<uint8_t> records;  // stride bytes each
  size_t stride = 8;
  std::vector<uint8_t> data;

  void add(uint32_t offset, uint16_t level, uint16_t format) {
    const size_t at = records.size();
    records.resize(at + stride, 0xCD);  // padding the builder must skip
    MicromapTriangleKHR t{offset, level, format};
    std::memcpy(records.data() + at, &t, sizeof t);
  }
  MicromapBuildInput input() const { return {usage, records.data(), stride, data, false}; }
};

void expectError(const Result<Micromap>& r, const std::string& fragment) {
  ASSERT_FALSE(r.ok()) << "expected an error containing '" << fragment << "'";
  EXPECT_NE(r.message().find(fragment), std::string::npos) << r.message();
}

}  // namespace

TEST(MicromapBuild, RepacksDataAndKeepsStates) {
  Inputs in;
  in.stride = 12;
  in.usage = {{1, 2, kFormat4State}, {1, 0, kFormat2State}};
  in.data.assign(64, 0);
  // A level-2 4-state triangle at byte 9, a level-0 2-state one at byte 3.
  for (uint32_t i = 0; i < 16; ++i)
    encodeState(in.data.data(), 9, kFormat4State, i, MicromapState(i % 4));
  encodeState(in.data.data(), 3, kFormat2State, 0, MicromapState::kOpaque);
  in.add(9, 2, kFormat4State);
  in.add(3, 0, kFormat2State);
  auto m = Micromap::build(in.input());
  ASSERT_TRUE(m.ok()) << m.message();
  EXPECT_EQ(m->triangleCount(), 2u);
  EXPECT_EQ(m->data().size(), 5u);  // 4 + 1 bytes, densely packed
  EXPECT_EQ(m->size(), 2 * 8 + 5u);
  for (uint32_t i = 0; i < 16; ++i) EXPECT_EQ(m->state(0, i), MicromapState(i % 4));
  EXPECT_EQ(m->state(1, 0), MicromapState::kOpaque);
  auto sizes = micromapBuildSizes(in.usage);
  ASSERT_TRUE(sizes.ok());
  EXPECT_EQ(sizes->micromapSize, m->size());
}

TEST(MicromapBuild, ReportsEmulatedLimits) {
  const auto p = emulatedMicromapProperties();
  EXPECT_EQ(p.maxOpacity2StateSubdivisionLevel, 15u);
  EXPECT_EQ(p.maxOpacity4StateSubdivisionLevel, 15u);
  EXPECT_EQ(p.maxOpacityLossy4StateSubdivisionLevel, 15u);
  EXPECT_GE(p.maxMicromapTriangles, 1u << 27);
  EXPECT_EQ(emulatedMicromapFeatures().micromap, VK_TRUE);
}

TEST(MicromapBuild, RejectsUnknownFormat) {
  Inputs in;
  in.usage = {{1, 0, 3}};
  in.data.assign(4, 0);
  in.add(0, 0, 3);
  expectError(Micromap::build(in.input()), "usageCounts[0]: unknown format 3");
  in.usage = {{1, 0, kFormat2State}};
  in.records.clear();
  in.add(0, 0, 7);
  expectError(Micromap::build(in.input()), "triangleArray[0]: unknown format 7");
}

TEST(MicromapBuild, RejectsLevelAboveLimit) {
  Inputs in;
  in.usage = {{1, 16, kFormat2State}};
  expectError(Micromap::build(in.input()),
              "usageCounts[0]: subdivisionLevel 16 exceeds maxOpacity2StateSubdivisionLevel 15");
  auto limits = emulatedMicromapProperties();
  limits.maxOpacity4StateSubdivisionLevel = 3;
  in.usage = {{1, 4, kFormat4State}};
  in.data.assign(64, 0);
  in.add(0, 4, kFormat4State);
  auto r = Micromap::build(in.input(), limits);
  expectError(r, "exceeds maxOpacity4StateSubdivisionLevel 3");
}

TEST(MicromapBuild, RejectsHistogramMismatch) {
  Inputs in;
  in.usage = {{2, 1, kFormat2State}};
  in.data.assign(8, 0);
  in.add(0, 1, kFormat2State);
  in.add(1, 2, kFormat2State);  // level 2 where the histogram says level 1
  expectError(Micromap::build(in.input()),
              "the histogram lists 2 triangles of level 1 2-state but triangleArray has 1");
}

TEST(MicromapBuild, RejectsDataOutsideAndOverlap) {
  Inputs in;
  in.usage = {{1, 3, kFormat4State}};
  in.data.assign(20, 0);
  in.add(8, 3, kFormat4State);  // 16 bytes from 8: ends at 24 > 20
  expectError(
      Micromap::build(in.input()),
      "triangleArray[0]: data region [8, 24) of a level-3 4-state triangle lies outside the "
      "20-byte data");
  Inputs ov;
  ov.usage = {{2, 2, kFormat2State}};
  ov.data.assign(8, 0);
  ov.add(0, 2, kFormat2State);  // [0, 2)
  ov.add(1, 2, kFormat2State);  // [1, 3) overlaps
  expectError(Micromap::build(ov.input()),
              "triangleArray[1]: data region at 1 overlaps that of triangleArray[0] [0, 2)");
}

TEST(MicromapBuild, RejectsBadStride) {
  Inputs in;
  in.usage = {{1, 0, kFormat2State}};
  in.data.assign(1, 0);
  in.add(0, 0, kFormat2State);
  auto input = in.input();
  input.triangleArrayStride = 10;
  expectError(Micromap::build(input),
              "triangleArrayStride 10 must be a multiple of 4 and at least 8");
  input.triangleArrayStride = 4;
  expectError(Micromap::build(input), "triangleArrayStride 4");
}

TEST(MicromapBuild, RejectsTooManyTriangles) {
  auto limits = emulatedMicromapProperties();
  limits.maxMicromapTriangles = 3;
  const MicromapUsageKHR usage[] = {{2, 0, kFormat2State}, {2, 1, kFormat4State}};
  auto sizes = micromapBuildSizes(usage, limits);
  ASSERT_FALSE(sizes.ok());
  EXPECT_NE(sizes.message().find("4 triangles exceed maxMicromapTriangles 3"), std::string::npos)
      << sizes.message();
  // The default limit is far above this.
  EXPECT_TRUE(micromapBuildSizes(usage).ok());
}
