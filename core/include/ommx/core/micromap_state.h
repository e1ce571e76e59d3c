// Micro-triangle states: their encoding in micromap data and the special
// indices that give a whole triangle one state.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>

#include "ommx/core/vk_khr_opacity_micromap.h"
#include "ommx/table_layout.h"

namespace ommx {

// 4-state values; a 2-state map uses only the first two.
enum class MicromapState : uint8_t {
  kTransparent = OMMX_STATE_TRANSPARENT,
  kOpaque = OMMX_STATE_OPAQUE,
  kUnknownTransparent = OMMX_STATE_UNKNOWN_TRANSPARENT,
  kUnknownOpaque = OMMX_STATE_UNKNOWN_OPAQUE,
};

inline constexpr bool isKnownFormat(uint32_t format) {
  return format == kFormat2State || format == kFormat4State;
}

// Bits per micro-triangle: 1 for 2-state, 2 for 4-state.
inline constexpr uint32_t stateBits(uint32_t format) { return format == kFormat4State ? 2u : 1u; }

inline constexpr uint64_t microTriangleCount(uint32_t subdivisionLevel) {
  return uint64_t(1) << (2u * subdivisionLevel);
}

// Bytes one micromap triangle's states occupy: ceil(4^L * bits / 8).
inline constexpr uint64_t triangleDataSize(uint32_t subdivisionLevel, uint32_t format) {
  return (microTriangleCount(subdivisionLevel) * stateBits(format) + 7u) / 8u;
}

// The state of micro-triangle `microIndex` of the triangle whose data starts
// at byte `dataOffset`. States are packed LSB first. The caller has checked
// that the triangle's data lies within `data`.
inline MicromapState decodeState(const uint8_t* data, uint64_t dataOffset, uint32_t format,
                                 uint32_t microIndex) {
  const uint32_t bits = stateBits(format);
  const uint64_t bit = uint64_t(microIndex) * bits;
  const uint8_t byte = data[dataOffset + bit / 8u];
  return MicromapState((byte >> (bit % 8u)) & ((1u << bits) - 1u));
}

// Writes a state; the inverse of decodeState, for builders and tests.
inline void encodeState(uint8_t* data, uint64_t dataOffset, uint32_t format, uint32_t microIndex,
                        MicromapState state) {
  const uint32_t bits = stateBits(format);
  const uint64_t bit = uint64_t(microIndex) * bits;
  uint8_t& byte = data[dataOffset + bit / 8u];
  const uint32_t mask = ((1u << bits) - 1u) << (bit % 8u);
  byte = uint8_t((byte & ~mask) | ((uint32_t(state) << (bit % 8u)) & mask));
}

// Width in bytes of a micromap index of this type; 0 for NONE or an invalid type.
inline constexpr uint32_t indexTypeSize(uint32_t indexType) {
  switch (indexType) {
    case kIndexTypeUint8:
      return 1;
    case kIndexTypeUint16:
      return 2;
    case kIndexTypeUint32:
      return 4;
    default:
      return 0;
  }
}

// The index type's code in the lookup's geometry records
// (OMMX_GEOMETRY_INDEX_MASK of ommx/table_layout.h): NONE for NONE or an
// invalid type.
inline constexpr uint32_t indexTypeCode(uint32_t indexType) {
  switch (indexType) {
    case kIndexTypeUint8:
      return OMMX_INDEX_CODE_UINT8;
    case kIndexTypeUint16:
      return OMMX_INDEX_CODE_UINT16;
    case kIndexTypeUint32:
      return OMMX_INDEX_CODE_UINT32;
    default:
      return OMMX_INDEX_CODE_NONE;
  }
}

inline constexpr bool isValidIndexType(uint32_t indexType) {
  return indexType == kIndexTypeNone || indexTypeSize(indexType) != 0;
}

// If `raw`, read as `indexType`, is the unsigned cast of a special index
// (0xFF..0xFC for UINT8, 0xFFFF..0xFFFC for UINT16, 0xFFFFFFFF..0xFFFFFFFC
// for UINT32), the state it stands for. With VK_INDEX_TYPE_NONE the index is
// the triangle's own index and is never special.
inline std::optional<MicromapState> specialIndexState(uint32_t raw, uint32_t indexType) {
  const uint32_t size = indexTypeSize(indexType);
  if (size == 0) return std::nullopt;
  const uint32_t all = size == 4 ? 0xFFFFFFFFu : (1u << (8u * size)) - 1u;
  const uint32_t fromTop = all - (raw & all);  // -1 -> 0, ..., -4 -> 3
  if (fromTop > 3u) return std::nullopt;
  return MicromapState(fromTop);  // FULLY_TRANSPARENT(-1) is state 0, ..., UNKNOWN_OPAQUE(-4) is 3
}

// The raw index of geometry triangle `primitive`: read as `indexType` at
// indexData + indexStride * primitive, or `primitive` itself for NONE.
inline uint32_t readMicromapIndex(const void* indexData, size_t indexStride, uint32_t indexType,
                                  uint32_t primitive) {
  const auto* p = static_cast<const uint8_t*>(indexData) + indexStride * size_t(primitive);
  switch (indexType) {
    case kIndexTypeUint8:
      return p[0];
    case kIndexTypeUint16:
      return uint32_t(p[0]) | uint32_t(p[1]) << 8u;
    case kIndexTypeUint32:
      return uint32_t(p[0]) | uint32_t(p[1]) << 8u | uint32_t(p[2]) << 16u | uint32_t(p[3]) << 24u;
    default:
      return primitive;
  }
}

}  // namespace ommx
