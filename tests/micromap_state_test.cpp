#include "ommx/core/micromap_state.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

using namespace ommx;

TEST(MicromapState, TriangleDataSizes) {
  EXPECT_EQ(triangleDataSize(0, kFormat2State), 1u);
  EXPECT_EQ(triangleDataSize(1, kFormat2State), 1u);
  EXPECT_EQ(triangleDataSize(2, kFormat2State), 2u);
  EXPECT_EQ(triangleDataSize(0, kFormat4State), 1u);
  EXPECT_EQ(triangleDataSize(1, kFormat4State), 1u);
  EXPECT_EQ(triangleDataSize(2, kFormat4State), 4u);
  EXPECT_EQ(triangleDataSize(15, kFormat4State), uint64_t(1) << 28);
}

TEST(MicromapState, DecodesLsbFirst2State) {
  // 0b10110010: micro-triangles 1, 4, 5, 7 opaque.
  const uint8_t data[] = {0xAA, 0xB2};
  const int expected[8] = {0, 1, 0, 0, 1, 1, 0, 1};
  for (uint32_t i = 0; i < 8; ++i)
    EXPECT_EQ(int(decodeState(data, 1, kFormat2State, i)), expected[i]) << i;
}

TEST(MicromapState, DecodesLsbFirst4State) {
  // 0b11100100 holds states 0, 1, 2, 3 from the least significant pair up.
  const uint8_t data[] = {0x00, 0x00, 0x00, 0xE4, 0x1B};
  for (uint32_t i = 0; i < 4; ++i) EXPECT_EQ(uint32_t(decodeState(data, 3, kFormat4State, i)), i);
  for (uint32_t i = 0; i < 4; ++i)
    EXPECT_EQ(uint32_t(decodeState(data, 3, kFormat4State, 4 + i)), 3 - i);
}

TEST(MicromapState, EncodeDecodeRoundTripAtAnyByteOffset) {
  std::mt19937 rng(7);
  for (uint32_t format : {uint32_t(kFormat2State), uint32_t(kFormat4State)}) {
    for (uint32_t offset : {0u, 1u, 2u, 3u, 5u, 17u}) {
      std::vector<uint8_t> data(offset + triangleDataSize(4, format), 0x5A);
      std::vector<MicromapState> states(256);
      for (auto& s : states) s = MicromapState(rng() % (format == kFormat4State ? 4 : 2));
      for (uint32_t i = 0; i < 256; ++i) encodeState(data.data(), offset, format, i, states[i]);
      for (uint32_t i = 0; i < offset; ++i) EXPECT_EQ(data[i], 0x5A) << "byte before the triangle";
      for (uint32_t i = 0; i < 256; ++i)
        ASSERT_EQ(decodeState(data.data(), offset, format, i), states[i]);
    }
  }
}

TEST(MicromapState, SpecialIndicesAreUnsignedCastsPerIndexType) {
  struct Case {
    uint32_t raw, type;
    int expected;  // state, or -1 when not special
  };
  const Case cases[] = {
      {0xFF, kIndexTypeUint8, 0},         {0xFE, kIndexTypeUint8, 1},
      {0xFD, kIndexTypeUint8, 2},         {0xFC, kIndexTypeUint8, 3},
      {0xFB, kIndexTypeUint8, -1},        {0x00, kIndexTypeUint8, -1},
      {0xFFFF, kIndexTypeUint16, 0},      {0xFFFC, kIndexTypeUint16, 3},
      {0xFFFB, kIndexTypeUint16, -1},     {0xFF, kIndexTypeUint16, -1},
      {0xFFFFFFFF, kIndexTypeUint32, 0},  {0xFFFFFFFE, kIndexTypeUint32, 1},
      {0xFFFFFFFD, kIndexTypeUint32, 2},  {0xFFFFFFFC, kIndexTypeUint32, 3},
      {0xFFFFFFFB, kIndexTypeUint32, -1}, {0xFFFF, kIndexTypeUint32, -1},
      {0xFFFFFFFF, kIndexTypeNone, -1},   {3, kIndexTypeNone, -1},
  };
  for (const Case& c : cases) {
    auto s = specialIndexState(c.raw, c.type);
    if (c.expected < 0)
      EXPECT_FALSE(s.has_value()) << std::hex << c.raw << " type " << std::dec << c.type;
    else
      EXPECT_EQ(int(s.value_or(MicromapState(9))), c.expected) << std::hex << c.raw;
  }
  EXPECT_EQ(int32_t(kSpecialFullyOpaque), -2);
}

TEST(MicromapState, ReadsIndicesWithStride) {
  const uint8_t bytes[] = {0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0xFF, 0xFF, 0xFF, 0xFF};
  EXPECT_EQ(readMicromapIndex(bytes, 1, kIndexTypeUint8, 2), 0x03u);
  EXPECT_EQ(readMicromapIndex(bytes, 2, kIndexTypeUint16, 1), 0x0403u);
  EXPECT_EQ(readMicromapIndex(bytes, 4, kIndexTypeUint16, 1), 0x0605u);
  EXPECT_EQ(readMicromapIndex(bytes, 4, kIndexTypeUint32, 1), 0x08070605u);
  EXPECT_EQ(readMicromapIndex(bytes, 8, kIndexTypeUint32, 1), 0xFFFFFFFFu);
  EXPECT_EQ(readMicromapIndex(nullptr, 0, kIndexTypeNone, 42), 42u);
}
