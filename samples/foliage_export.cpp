#include "foliage_export.h"

#include <cstring>
#include <fstream>

namespace ommx {
namespace {

struct Writer {
  std::vector<uint8_t> bytes;
  void u32(uint32_t v) { raw(&v, 4); }
  void raw(const void* p, size_t n) {
    const auto* b = static_cast<const uint8_t*>(p);
    bytes.insert(bytes.end(), b, b + n);
  }
  template <class T>
  void array(std::span<const T> v) {
    u32(uint32_t(v.size()));
    raw(v.data(), v.size_bytes());
  }
};

}  // namespace

Status writeFoliageScene(const std::string& path, const FoliageExport& s) {
  if (s.params.size() != 96)
    return Status::error("--export: the push constants are " + std::to_string(s.params.size()) +
                         " bytes, the format has 96");
  const BakeResult& bake = *s.bake;
  Writer w;
  w.u32(0x4C46584Fu);  // "OXFL"
  w.u32(1);
  w.u32(s.width);
  w.u32(s.height);
  w.raw(s.params.data(), s.params.size());
  w.u32(s.alphaSize);
  w.raw(s.alpha.data(), s.alpha.size_bytes());
  w.u32(uint32_t(s.cardPositions.size() / 3));
  w.raw(s.cardPositions.data(), s.cardPositions.size_bytes());
  w.raw(s.cardUvs.data(), s.cardUvs.size_bytes());
  w.u32(uint32_t(s.environment.size()));
  for (const auto& g : s.environment) {
    w.u32(uint32_t(g.size() / 3));
    w.raw(g.data(), g.size() * 4);
  }
  w.array(std::span<const MicromapUsageKHR>(bake.usage));
  w.array(std::span<const MicromapTriangleKHR>(bake.triangles));
  w.array(std::span<const uint8_t>(bake.data));
  // UINT8 micromap indices are KHR only: an EXT program gets UINT16, with
  // the special indices as UINT16's patterns.
  if (bake.indexType == kIndexTypeUint8) {
    w.u32(kIndexTypeUint16);
    w.u32(uint32_t(bake.signedIndices.size() * 2));
    for (int64_t i : bake.signedIndices) {
      const uint16_t v = uint16_t(i);  // -1..-4 become 0xFFFF..0xFFFC
      w.raw(&v, 2);
    }
  } else {
    w.u32(bake.indexType);
    w.array(std::span<const uint8_t>(bake.indices));
  }
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(w.bytes.data()), std::streamsize(w.bytes.size()));
  if (!out) return Status::error("--export: cannot write '" + path + "'");
  return {};
}

}  // namespace ommx
