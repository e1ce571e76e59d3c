#include "ommx/micromap.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <string>
#include <utility>

#include "ommx/bird_curve.h"

namespace ommx {
namespace {

std::string formatName(uint32_t format) {
  switch (format) {
    case kFormat2State: return "2-state";
    case kFormat4State: return "4-state";
    default: return "format " + std::to_string(format);
  }
}

uint32_t maxLevel(uint32_t format, bool lossy,
                  const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  if (format == kFormat2State) return limits.maxOpacity2StateSubdivisionLevel;
  return lossy ? limits.maxOpacityLossy4StateSubdivisionLevel
               : limits.maxOpacity4StateSubdivisionLevel;
}

const char* maxLevelName(uint32_t format, bool lossy) {
  if (format == kFormat2State) return "maxOpacity2StateSubdivisionLevel";
  return lossy ? "maxOpacityLossy4StateSubdivisionLevel" : "maxOpacity4StateSubdivisionLevel";
}

// The checks a (level, format) pair must pass, wherever it appears.
Status checkLevelAndFormat(const std::string& where, uint32_t level, uint32_t format, bool lossy,
                           const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  if (!isKnownFormat(format))
    return Status::error(where + ": unknown format " + std::to_string(format) +
                         " (expected 1 = 2-state or 2 = 4-state)");
  const uint32_t max = maxLevel(format, lossy, limits);
  if (level > max)
    return Status::error(where + ": subdivisionLevel " + std::to_string(level) + " exceeds " +
                         maxLevelName(format, lossy) + " " + std::to_string(max));
  return {};
}

struct HistogramTotals {
  uint64_t triangles = 0;
  uint64_t dataBytes = 0;
  std::map<std::pair<uint32_t, uint32_t>, uint64_t> perBin;  // (level, format) -> count
};

Result<HistogramTotals> sumHistogram(std::span<const MicromapUsageKHR> usage, bool lossy,
                                     const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  HistogramTotals totals;
  for (size_t i = 0; i < usage.size(); ++i) {
    const MicromapUsageKHR& bin = usage[i];
    if (Status s = checkLevelAndFormat("usageCounts[" + std::to_string(i) + "]",
                                       bin.subdivisionLevel, bin.format, lossy, limits);
        !s)
      return s;
    totals.triangles += bin.count;
    totals.dataBytes += uint64_t(bin.count) * triangleDataSize(bin.subdivisionLevel, bin.format);
    totals.perBin[{bin.subdivisionLevel, bin.format}] += bin.count;
  }
  if (totals.triangles > limits.maxMicromapTriangles)
    return Status::error("usageCounts: " + std::to_string(totals.triangles) +
                         " triangles exceed maxMicromapTriangles " +
                         std::to_string(limits.maxMicromapTriangles));
  return totals;
}

}  // namespace

PhysicalDeviceOpacityMicromapPropertiesKHR emulatedMicromapProperties() {
  PhysicalDeviceOpacityMicromapPropertiesKHR p{};
  p.maxOpacity2StateSubdivisionLevel = kMaxSubdivisionLevel;
  p.maxOpacity4StateSubdivisionLevel = kMaxSubdivisionLevel;
  p.maxOpacityLossy4StateSubdivisionLevel = kMaxSubdivisionLevel;
  // The minimum the extension allows; the tables index triangles with 32 bits
  // and a storage buffer of 2^27 records is already 1 GiB.
  p.maxMicromapTriangles = 1u << 27;
  return p;
}

PhysicalDeviceOpacityMicromapFeaturesKHR emulatedMicromapFeatures() {
  PhysicalDeviceOpacityMicromapFeaturesKHR f{};
  f.micromap = VK_TRUE;
  return f;
}

Result<MicromapBuildSizes> micromapBuildSizes(
    std::span<const MicromapUsageKHR> usageCounts,
    const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  Result<HistogramTotals> totals = sumHistogram(usageCounts, false, limits);
  if (!totals) return totals.status();
  MicromapBuildSizes sizes;
  sizes.micromapSize = totals->triangles * sizeof(MicromapTriangleKHR) + totals->dataBytes;
  return sizes;
}

Result<Micromap> Micromap::build(const MicromapBuildInput& input,
                                 const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  if (input.triangleArrayStride < sizeof(MicromapTriangleKHR) || input.triangleArrayStride % 4)
    return Status::error("triangleArrayStride " + std::to_string(input.triangleArrayStride) +
                         " must be a multiple of 4 and at least 8");
  Result<HistogramTotals> totals = sumHistogram(input.usageCounts, input.lossy, limits);
  if (!totals) return totals.status();
  if (totals->triangles > 0 && input.triangleArray == nullptr)
    return Status::error("triangleArray is null but usageCounts describe " +
                         std::to_string(totals->triangles) + " triangles");

  // Read the records and check each one on its own.
  const uint32_t count = uint32_t(totals->triangles);
  std::vector<MicromapTriangleKHR> records(count);
  std::map<std::pair<uint32_t, uint32_t>, uint64_t> seen;
  for (uint32_t i = 0; i < count; ++i) {
    std::memcpy(&records[i],
                static_cast<const uint8_t*>(input.triangleArray) + size_t(i) * input.triangleArrayStride,
                sizeof(MicromapTriangleKHR));
    const MicromapTriangleKHR& t = records[i];
    const std::string where = "triangleArray[" + std::to_string(i) + "]";
    if (Status s = checkLevelAndFormat(where, t.subdivisionLevel, t.format, input.lossy, limits); !s)
      return s;
    const uint64_t end = uint64_t(t.dataOffset) + triangleDataSize(t.subdivisionLevel, t.format);
    if (end > input.data.size())
      return Status::error(where + ": data region [" + std::to_string(t.dataOffset) + ", " +
                           std::to_string(end) + ") of a level-" +
                           std::to_string(t.subdivisionLevel) + " " + formatName(t.format) +
                           " triangle lies outside the " + std::to_string(input.data.size()) +
                           "-byte data");
    ++seen[{t.subdivisionLevel, t.format}];
  }

  // The histogram must describe exactly these records.
  for (const auto& [bin, n] : totals->perBin) {
    const uint64_t actual = seen.count(bin) ? seen[bin] : 0;
    if (actual != n)
      return Status::error("usageCounts: the histogram lists " + std::to_string(n) +
                           " triangles of level " + std::to_string(bin.first) + " " +
                           formatName(bin.second) + " but triangleArray has " +
                           std::to_string(actual));
  }
  for (const auto& [bin, n] : seen)
    if (!totals->perBin.count(bin))
      return Status::error("usageCounts: triangleArray has " + std::to_string(n) +
                           " triangles of level " + std::to_string(bin.first) + " " +
                           formatName(bin.second) + " that the histogram does not list");

  // No two triangles may share data bytes.
  std::vector<uint32_t> byOffset(count);
  for (uint32_t i = 0; i < count; ++i) byOffset[i] = i;
  std::sort(byOffset.begin(), byOffset.end(), [&](uint32_t a, uint32_t b) {
    return records[a].dataOffset != records[b].dataOffset ? records[a].dataOffset < records[b].dataOffset
                                                          : a < b;
  });
  for (uint32_t k = 1; k < count; ++k) {
    const MicromapTriangleKHR& prev = records[byOffset[k - 1]];
    const uint64_t prevEnd = prev.dataOffset + triangleDataSize(prev.subdivisionLevel, prev.format);
    if (records[byOffset[k]].dataOffset < prevEnd)
      return Status::error("triangleArray[" + std::to_string(byOffset[k]) + "]: data region at " +
                           std::to_string(records[byOffset[k]].dataOffset) +
                           " overlaps that of triangleArray[" + std::to_string(byOffset[k - 1]) +
                           "] [" + std::to_string(prev.dataOffset) + ", " +
                           std::to_string(prevEnd) + ")");
  }

  // Repack densely in record order.
  Micromap m;
  m.lossy_ = input.lossy;
  m.usage_.assign(input.usageCounts.begin(), input.usageCounts.end());
  m.data_.reserve(totals->dataBytes);
  m.triangles_ = std::move(records);
  for (MicromapTriangleKHR& t : m.triangles_) {
    const uint64_t size = triangleDataSize(t.subdivisionLevel, t.format);
    const uint64_t packedOffset = m.data_.size();
    m.data_.insert(m.data_.end(), input.data.begin() + t.dataOffset,
                   input.data.begin() + t.dataOffset + size);
    if (packedOffset > UINT32_MAX)
      return Status::error("micromap data exceeds 4 GiB; dataOffset cannot address it");
    t.dataOffset = uint32_t(packedOffset);
  }
  return m;
}

MicromapState Micromap::stateAt(uint32_t triangle, float u, float v) const {
  return state(triangle, birdCurveIndex(u, v, triangles_[triangle].subdivisionLevel));
}

}  // namespace ommx
