// A micromap built from the extension's own build inputs: a histogram of
// VkMicromapUsageKHR bins, an array of VkMicromapTriangleKHR records with a
// stride, and the state data they point into. Building validates the inputs
// and repacks the data densely, so a micromap's size depends only on its
// histogram, as the extension's size query promises.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "ommx/core/micromap_state.h"
#include "ommx/core/status.h"
#include "ommx/core/vk_khr_opacity_micromap.h"

namespace ommx {

// The emulation's limits, in the shape of the KHR properties structure.
// Every level 0..15 is supported for every format (see kMaxSubdivisionLevel).
PhysicalDeviceOpacityMicromapPropertiesKHR emulatedMicromapProperties();
PhysicalDeviceOpacityMicromapFeaturesKHR emulatedMicromapFeatures();

struct MicromapBuildInput {
  std::span<const MicromapUsageKHR> usageCounts;
  // triangleCount records of VkMicromapTriangleKHR, `triangleArrayStride`
  // bytes apart; triangleCount is the sum of the usage counts.
  const void* triangleArray = nullptr;
  size_t triangleArrayStride = sizeof(MicromapTriangleKHR);
  std::span<const uint8_t> data;
  // Built with VK_BUILD_ACCELERATION_STRUCTURE_MICROMAP_LOSSY_BIT_KHR.
  bool lossy = false;
};

// VkMicromapBuildSizesInfo: what a build of this histogram needs.
struct MicromapBuildSizes {
  uint64_t micromapSize = 0;      // bytes of records and packed states
  uint64_t buildScratchSize = 0;  // the host build needs no scratch memory
};

// Sizes from the histogram alone; fails on an unknown format, a level above
// the limits, or more triangles than maxMicromapTriangles.
Result<MicromapBuildSizes> micromapBuildSizes(
    std::span<const MicromapUsageKHR> usageCounts,
    const PhysicalDeviceOpacityMicromapPropertiesKHR& limits = emulatedMicromapProperties());

// The first 32 bytes of a serialized micromap, as for acceleration
// structures (VkAccelerationStructureVersionInfoKHR::pVersionData).
inline constexpr size_t kMicromapVersionDataSize = 2 * VK_UUID_SIZE;

enum class MicromapCompatibility { kCompatible, kIncompatible };

// The shape of vkGetDeviceAccelerationStructureCompatibilityKHR for
// micromaps: can serialized data with this version header be deserialized?
MicromapCompatibility micromapCompatibility(const uint8_t versionData[kMicromapVersionDataSize]);

// The driver and compatibility UUIDs this build of the emulation writes.
void emulationVersionData(uint8_t versionData[kMicromapVersionDataSize]);

// The size of the device image (glsl/ommx/micromap_layout.h) of a micromap
// built from this histogram: what the ommx layer reports as micromapSize.
// Fails as micromapBuildSizes does, and when the image would exceed the
// 32-bit offsets of its records.
Result<uint64_t> micromapDeviceImageSize(
    std::span<const MicromapUsageKHR> usageCounts,
    const PhysicalDeviceOpacityMicromapPropertiesKHR& limits = emulatedMicromapProperties());

// Where the parts of a device image (glsl/ommx/micromap_layout.h) lie for a
// histogram of `usageCount` bins, `triangles` records and `dataBytes` packed
// states; all offsets in bytes from the image start.
struct MicromapImageLayout {
  uint64_t usageCount = 0, triangles = 0, dataBytes = 0;
  uint64_t records = 0, data = 0, size = 0;
  uint64_t serializedSize = 0;  // what vkCmdCopyMicromapToMemoryEXT writes
};
MicromapImageLayout micromapImageLayout(uint64_t usageCount, uint64_t triangles,
                                        uint64_t dataBytes);

// The header words of an image of this layout (OMMX_MM_HEADER_WORDS), with
// the INVALID flag when `invalid` (then the layout is micromapImageLayout(0,
// 0, 0): an image with no triangles). The one producer of header words on
// the host: Micromap::deviceImage and the ommx layer's builds use it.
inline constexpr size_t kMicromapImageHeaderWords = 12;
std::array<uint32_t, kMicromapImageHeaderWords> micromapImageHeader(const MicromapImageLayout& l,
                                                                    bool invalid = false);

class Micromap {
 public:
  static Result<Micromap> build(
      const MicromapBuildInput& input,
      const PhysicalDeviceOpacityMicromapPropertiesKHR& limits = emulatedMicromapProperties());

  uint32_t triangleCount() const { return uint32_t(triangles_.size()); }
  // Records as stored: dataOffset refers to data(), not to the build input.
  std::span<const MicromapTriangleKHR> triangles() const { return triangles_; }
  std::span<const uint8_t> data() const { return data_; }
  std::span<const MicromapUsageKHR> usageCounts() const { return usage_; }
  bool lossy() const { return lossy_; }
  uint64_t size() const { return triangles_.size() * sizeof(MicromapTriangleKHR) + data_.size(); }

  // VK_COPY_ACCELERATION_STRUCTURE_MODE_CLONE / _COMPACT. The stored form is
  // already dense, so the compacted size equals size().
  Micromap clone() const { return *this; }
  Micromap compact() const { return *this; }
  uint64_t compactedSize() const { return size(); }

  // Serialization (the shape of vkCmdCopyAccelerationStructureToMemoryKHR):
  // a header with the driver and compatibility UUIDs and both sizes, then
  // the histogram, the records and the data.
  uint64_t serializedSize() const;
  std::vector<uint8_t> serialize() const;
  // Refuses data from an incompatible emulation, truncated or inconsistent
  // data; the contents are validated as by build().
  static Result<Micromap> deserialize(
      std::span<const uint8_t> bytes,
      const PhysicalDeviceOpacityMicromapPropertiesKHR& limits = emulatedMicromapProperties());

  // The device image (glsl/ommx/micromap_layout.h): the exact bytes the
  // layer's GPU build writes for the same inputs. Its size is
  // micromapDeviceImageSize(usageCounts()).
  std::vector<uint8_t> deviceImage() const;

  // Precondition: triangle < triangleCount(), microIndex < 4^level.
  MicromapState state(uint32_t triangle, uint32_t microIndex) const {
    const MicromapTriangleKHR& t = triangles_[triangle];
    return decodeState(data_.data(), t.dataOffset, t.format, microIndex);
  }
  // The state at barycentrics (u, v), located with the bird curve.
  MicromapState stateAt(uint32_t triangle, float u, float v) const;
  // Whether every micro-triangle of `triangle` is opaque (kOpaque, not an
  // unknown state), read from the packed data a byte at a time.
  bool isEntirelyOpaque(uint32_t triangle) const;

 private:
  std::vector<MicromapTriangleKHR> triangles_;
  std::vector<uint8_t> data_;
  std::vector<MicromapUsageKHR> usage_;
  bool lossy_ = false;
};

}  // namespace ommx
