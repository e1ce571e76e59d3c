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

namespace {

uint32_t wordAt(const std::vector<uint8_t>& bytes, size_t at) {
  uint32_t v;
  std::memcpy(&v, bytes.data() + at, 4);
  return v;
}

// The device image of glsl/ommx/micromap_layout.h, checked against the
// layout worked out by hand for two triangles given in reverse data order.
TEST(MicromapDeviceImage, LayoutOfTwoTriangles) {
  Inputs in;
  in.usage = {{1, 0, 1}, {1, 2, 2}};  // a 1-byte 2-state and a 4-byte 4-state triangle
  in.data = {0xAA, 0xBB, 0x11, 0x22, 0x33, 0x44, 0x01};
  in.add(6, 0, 1);  // triangle 0: the last byte
  in.add(2, 2, 2);  // triangle 1: bytes 2..5
  auto m = Micromap::build(in.input());
  ASSERT_TRUE(m.ok()) << m.message();
  const std::vector<uint8_t> image = m->deviceImage();
  // 48 header + 2 usage bins (24) = 72 -> records at 72, data at 88, 5 bytes -> 96.
  ASSERT_EQ(image.size(), 96u);
  EXPECT_EQ(micromapDeviceImageSize(in.usage).value(), 96u);
  EXPECT_EQ(wordAt(image, 0), 0x444D584Fu);
  EXPECT_EQ(wordAt(image, 4), 1u);   // version
  EXPECT_EQ(wordAt(image, 8), 0u);   // flags
  EXPECT_EQ(wordAt(image, 12), 2u);  // triangles
  EXPECT_EQ(wordAt(image, 16), 72u);
  EXPECT_EQ(wordAt(image, 20), 88u);
  EXPECT_EQ(wordAt(image, 24), 5u);  // data bytes
  EXPECT_EQ(wordAt(image, 28), 2u);  // usage bins
  EXPECT_EQ(wordAt(image, 32), 96u);
  EXPECT_EQ(wordAt(image, 36), 72u + 24u + 16u + 5u);  // serialized size
  EXPECT_EQ(wordAt(image, 48 + 12 + 4), 2u);           // second bin's level
  EXPECT_EQ(wordAt(image, 72), 88u);                   // triangle 0 first in the data
  EXPECT_EQ(wordAt(image, 76), 0u | 1u << 16);
  EXPECT_EQ(wordAt(image, 80), 89u);
  EXPECT_EQ(wordAt(image, 84), 2u | 2u << 16);
  const std::vector<uint8_t> data(image.begin() + 88, image.end());
  EXPECT_EQ(data, (std::vector<uint8_t>{0x01, 0x11, 0x22, 0x33, 0x44, 0, 0, 0}));
}

TEST(MicromapDeviceImage, SizeRefusesWhatTheBuildRefuses) {
  std::vector<MicromapUsageKHR> usage = {{1, 16, 1}};
  EXPECT_FALSE(micromapDeviceImageSize(usage).ok());
}

}  // namespace
