#include "ommx/core/micromap.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <string>
#include <utility>

#include "ommx/core/bird_curve.h"
#include "ommx/micromap_layout.h"

namespace ommx {
namespace {

std::string formatName(uint32_t format) {
  switch (format) {
    case kFormat2State:
      return "2-state";
    case kFormat4State:
      return "4-state";
    default:
      return "format " + std::to_string(format);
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
    std::memcpy(
        &records[i],
        static_cast<const uint8_t*>(input.triangleArray) + size_t(i) * input.triangleArrayStride,
        sizeof(MicromapTriangleKHR));
    const MicromapTriangleKHR& t = records[i];
    const std::string where = "triangleArray[" + std::to_string(i) + "]";
    if (Status s = checkLevelAndFormat(where, t.subdivisionLevel, t.format, input.lossy, limits);
        !s)
      return s;
    const uint64_t end = uint64_t(t.dataOffset) + triangleDataSize(t.subdivisionLevel, t.format);
    if (end > input.data.size())
      return Status::error(
          where + ": data region [" + std::to_string(t.dataOffset) + ", " + std::to_string(end) +
          ") of a level-" + std::to_string(t.subdivisionLevel) + " " + formatName(t.format) +
          " triangle lies outside the " + std::to_string(input.data.size()) + "-byte data");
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
    return records[a].dataOffset != records[b].dataOffset
               ? records[a].dataOffset < records[b].dataOffset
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

namespace {

// Serialized layout after the 32 version bytes (all little-endian):
//   u64 serializedSize, u64 deserializedSize, u32 magic "OMXM", u32 format
//   version, u32 flags (bit 0 lossy), u32 usageCount, u32 triangleCount,
//   u32 dataSize, then usage records (12 bytes), triangle records (8 bytes),
//   data.
constexpr uint32_t kSerialMagic = 0x4D584D4Fu;  // "OMXM"
constexpr uint32_t kSerialVersion = 1;
constexpr size_t kSerialHeader = kMicromapVersionDataSize + 16 + 24;
// The layer's GPU serializer writes this format from micromap_layout.h.
static_assert(kSerialMagic == OMMX_MM_SERIAL_MAGIC && kSerialVersion == OMMX_MM_SERIAL_VERSION &&
              kSerialHeader == OMMX_MM_SERIAL_HEADER_BYTES);

// A fixed 128-bit identifier from a string (FNV-1a, two lanes).
void uuidOf(const char* text, uint8_t out[VK_UUID_SIZE]) {
  uint64_t a = 0xcbf29ce484222325ull, b = 0x84222325cbf29ce4ull;
  for (const char* c = text; *c; ++c) {
    a = (a ^ uint8_t(*c)) * 0x100000001b3ull;
    b = (b ^ uint8_t(*c)) * 0x100000001b3ull ^ (a >> 29);
  }
  std::memcpy(out, &a, 8);
  std::memcpy(out + 8, &b, 8);
}

template <class T>
void put(std::vector<uint8_t>& out, T v) {
  const size_t at = out.size();
  out.resize(at + sizeof(T));
  std::memcpy(out.data() + at, &v, sizeof(T));
}

}  // namespace

void emulationVersionData(uint8_t versionData[kMicromapVersionDataSize]) {
  uuidOf("ommx opacity micromap emulation", versionData);
  uuidOf("ommx micromap serialization 1", versionData + VK_UUID_SIZE);
}

MicromapCompatibility micromapCompatibility(const uint8_t versionData[kMicromapVersionDataSize]) {
  uint8_t ours[kMicromapVersionDataSize];
  emulationVersionData(ours);
  return std::memcmp(ours, versionData, kMicromapVersionDataSize) == 0
             ? MicromapCompatibility::kCompatible
             : MicromapCompatibility::kIncompatible;
}

uint64_t Micromap::serializedSize() const {
  return micromapImageLayout(usage_.size(), triangles_.size(), data_.size()).serializedSize;
}

std::vector<uint8_t> Micromap::serialize() const {
  std::vector<uint8_t> out(kMicromapVersionDataSize);
  emulationVersionData(out.data());
  put<uint64_t>(out, serializedSize());
  put<uint64_t>(out, size());
  put<uint32_t>(out, kSerialMagic);
  put<uint32_t>(out, kSerialVersion);
  put<uint32_t>(out, lossy_ ? 1u : 0u);
  put<uint32_t>(out, uint32_t(usage_.size()));
  put<uint32_t>(out, uint32_t(triangles_.size()));
  put<uint32_t>(out, uint32_t(data_.size()));
  for (const auto& u : usage_) put(out, u);
  for (const auto& t : triangles_) put(out, t);
  out.insert(out.end(), data_.begin(), data_.end());
  return out;
}

Result<Micromap> Micromap::deserialize(std::span<const uint8_t> bytes,
                                       const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  if (bytes.size() < kSerialHeader)
    return Status::error("serialized micromap: " + std::to_string(bytes.size()) +
                         " bytes, the header alone needs " + std::to_string(kSerialHeader));
  if (micromapCompatibility(bytes.data()) != MicromapCompatibility::kCompatible)
    return Status::error(
        "serialized micromap: driver/compatibility UUIDs do not match this emulation "
        "(VK_ACCELERATION_STRUCTURE_COMPATIBILITY_INCOMPATIBLE_KHR)");
  auto get = [&](size_t at, auto& v) { std::memcpy(&v, bytes.data() + at, sizeof(v)); };
  uint64_t serialized, deserialized;
  uint32_t magic, version, flags, usageCount, triangleCount, dataSize;
  size_t at = kMicromapVersionDataSize;
  get(at, serialized), at += 8;
  get(at, deserialized), at += 8;
  get(at, magic), at += 4;
  get(at, version), at += 4;
  get(at, flags), at += 4;
  get(at, usageCount), at += 4;
  get(at, triangleCount), at += 4;
  get(at, dataSize), at += 4;
  if (magic != kSerialMagic || version != kSerialVersion)
    return Status::error("serialized micromap: not an ommx micromap of format version 1");
  const uint64_t expected = kSerialHeader + uint64_t(usageCount) * sizeof(MicromapUsageKHR) +
                            uint64_t(triangleCount) * 8 + dataSize;
  if (serialized != expected || bytes.size() < expected)
    return Status::error("serialized micromap: the header describes " + std::to_string(expected) +
                         " bytes (serializedSize " + std::to_string(serialized) + ") but " +
                         std::to_string(bytes.size()) + " are given");
  std::vector<MicromapUsageKHR> usage(usageCount);
  std::memcpy(usage.data(), bytes.data() + at, usage.size() * sizeof(MicromapUsageKHR));
  at += usage.size() * sizeof(MicromapUsageKHR);
  const uint8_t* records = bytes.data() + at;
  at += size_t(triangleCount) * 8;
  MicromapBuildInput input{usage, records, 8, bytes.subspan(at, dataSize), (flags & 1u) != 0};
  uint64_t triangles = 0;
  for (const auto& u : usage) triangles += u.count;
  if (triangles != triangleCount)
    return Status::error("serialized micromap: the histogram counts " + std::to_string(triangles) +
                         " triangles but " + std::to_string(triangleCount) + " records are stored");
  auto m = Micromap::build(input, limits);
  if (!m) return Status::error("serialized micromap: " + m.message());
  if (m->size() != deserialized)
    return Status::error("serialized micromap: deserializedSize " + std::to_string(deserialized) +
                         " does not match the contents (" + std::to_string(m->size()) + ")");
  return m;
}

static_assert(kMicromapImageHeaderWords == OMMX_MM_HEADER_WORDS &&
              sizeof(MicromapUsageKHR) == OMMX_MM_USAGE_BYTES &&
              sizeof(MicromapTriangleKHR) == OMMX_MM_RECORD_BYTES);

MicromapImageLayout micromapImageLayout(uint64_t usageCount, uint64_t triangles,
                                        uint64_t dataBytes) {
  MicromapImageLayout l;
  l.usageCount = usageCount;
  l.triangles = triangles;
  l.dataBytes = dataBytes;
  l.records = OMMX_MM_RECORDS_OFFSET(usageCount);
  l.data = OMMX_MM_DATA_OFFSET(l.records, triangles);
  l.size = OMMX_MM_IMAGE_SIZE(l.data, dataBytes);
  l.serializedSize = OMMX_MM_SERIALIZED_SIZE(usageCount, triangles, dataBytes);
  return l;
}

std::array<uint32_t, kMicromapImageHeaderWords> micromapImageHeader(const MicromapImageLayout& l,
                                                                    bool invalid) {
  std::array<uint32_t, kMicromapImageHeaderWords> h{};
  h[OMMX_MM_W_MAGIC] = OMMX_MM_MAGIC;
  h[OMMX_MM_W_VERSION] = OMMX_MM_VERSION;
  h[OMMX_MM_W_FLAGS] = invalid ? OMMX_MM_FLAG_INVALID : 0u;
  h[OMMX_MM_W_TRIANGLE_COUNT] = uint32_t(l.triangles);
  h[OMMX_MM_W_RECORDS_OFFSET] = uint32_t(l.records);
  h[OMMX_MM_W_DATA_OFFSET] = uint32_t(l.data);
  h[OMMX_MM_W_DATA_SIZE] = uint32_t(l.dataBytes);
  h[OMMX_MM_W_USAGE_COUNT] = uint32_t(l.usageCount);
  h[OMMX_MM_W_IMAGE_SIZE] = uint32_t(l.size);
  h[OMMX_MM_W_SERIALIZED_SIZE_LO] = uint32_t(l.serializedSize);
  h[OMMX_MM_W_SERIALIZED_SIZE_HI] = uint32_t(l.serializedSize >> 32);
  h[OMMX_MM_W_RESERVED] = 0;
  return h;
}

Result<uint64_t> micromapDeviceImageSize(std::span<const MicromapUsageKHR> usageCounts,
                                         const PhysicalDeviceOpacityMicromapPropertiesKHR& limits) {
  Result<HistogramTotals> totals = sumHistogram(usageCounts, false, limits);
  if (!totals) return totals.status();
  const MicromapImageLayout l =
      micromapImageLayout(usageCounts.size(), totals->triangles, totals->dataBytes);
  // Records hold 32-bit offsets from the image start, and the header a 32-bit size.
  if (l.size > UINT32_MAX)
    return Status::error("usageCounts: the micromap image would take " + std::to_string(l.size) +
                         " bytes; record offsets are 32-bit");
  return l.size;
}

std::vector<uint8_t> Micromap::deviceImage() const {
  const MicromapImageLayout l = micromapImageLayout(usage_.size(), triangles_.size(), data_.size());
  std::vector<uint8_t> image(l.size, 0);
  auto word = [&](uint64_t at, uint32_t v) { std::memcpy(image.data() + at, &v, 4); };
  const auto header = micromapImageHeader(l);
  std::memcpy(image.data(), header.data(), sizeof(header));
  std::memcpy(image.data() + OMMX_MM_HEADER_BYTES, usage_.data(),
              usage_.size() * sizeof(MicromapUsageKHR));
  for (size_t i = 0; i < triangles_.size(); ++i) {
    const MicromapTriangleKHR& t = triangles_[i];
    const uint64_t at = l.records + i * OMMX_MM_RECORD_BYTES;
    word(at + 4 * OMMX_MM_R_DATA_OFFSET, uint32_t(l.data + t.dataOffset));
    word(at + 4 * OMMX_MM_R_LEVEL_FORMAT, uint32_t(t.subdivisionLevel) | uint32_t(t.format) << 16);
  }
  if (!data_.empty()) std::memcpy(image.data() + l.data, data_.data(), data_.size());
  return image;
}

MicromapState Micromap::stateAt(uint32_t triangle, float u, float v) const {
  return state(triangle, birdCurveIndex(u, v, triangles_[triangle].subdivisionLevel));
}

bool Micromap::isEntirelyOpaque(uint32_t triangle) const {
  const MicromapTriangleKHR& t = triangles_[triangle];
  // kOpaque is 1: 2-state bits all 1, 4-state pairs all 01.
  const uint8_t all = t.format == kFormat4State ? 0x55u : 0xFFu;
  const uint64_t bits = microTriangleCount(t.subdivisionLevel) * stateBits(t.format);
  const uint8_t* data = data_.data() + t.dataOffset;
  for (uint64_t i = 0; i < bits / 8u; ++i)
    if (data[i] != all) return false;
  const uint32_t rest = uint32_t(bits % 8u);
  const uint8_t mask = uint8_t((1u << rest) - 1u);
  return rest == 0 || (data[bits / 8u] & mask) == (all & mask);
}

}  // namespace ommx
