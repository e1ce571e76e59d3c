#include "scene_file.h"

#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace foliage {
namespace {

struct Reader {
  std::string path;
  std::vector<uint8_t> bytes;
  size_t at = 0;
  size_t start = 0;  // where the field being read (or just read) begins

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw std::runtime_error(path + ": " + field + " (byte " + std::to_string(start) +
                             "): " + what);
  }
  void raw(void* out, uint64_t n, const std::string& field) {
    start = at;
    if (n > bytes.size() - at)
      fail(field, "needs " + std::to_string(n) + " bytes, " + std::to_string(bytes.size() - at) +
                      " remain");
    std::memcpy(out, bytes.data() + at, size_t(n));
    at += size_t(n);
  }
  uint32_t u32(const std::string& field) {
    uint32_t v;
    raw(&v, 4, field);
    return v;
  }
  template <class T>
  std::vector<T> array(uint64_t count, const std::string& field) {
    start = at;
    if (count * sizeof(T) > bytes.size() - at)
      fail(field, std::to_string(count) + " elements need " + std::to_string(count * sizeof(T)) +
                      " bytes, " + std::to_string(bytes.size() - at) + " remain");
    std::vector<T> v(static_cast<size_t>(count));
    raw(v.data(), count * sizeof(T), field);
    return v;
  }
  template <class T>
  std::vector<T> counted(const std::string& field) {
    return array<T>(u32(field + " count"), field);
  }
};

}  // namespace

Scene readScene(const std::string& path) {
  Reader r{path};
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read '" + path + "'");
  r.bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  if (r.u32("magic") != 0x4C46584Fu) r.fail("magic", "not a foliage scene file (OXFL)");
  if (const uint32_t v = r.u32("version"); v != 1)
    r.fail("version", std::to_string(v) + " is not the supported version 1");
  Scene s;
  s.width = r.u32("width");
  s.height = r.u32("height");
  if (s.width == 0 || s.height == 0 || s.width > 8192 || s.height > 8192)
    r.fail("width/height", "must be in 1..8192");
  r.raw(s.params.data(), s.params.size(), "params");
  s.alphaSize = r.u32("alpha size");
  if (s.alphaSize == 0 || s.alphaSize > 8192) r.fail("alpha size", "must be in 1..8192");
  s.alpha = r.array<float>(uint64_t(s.alphaSize) * s.alphaSize, "alpha texels");
  const uint32_t vertices = r.u32("card vertex count");
  if (vertices % 3)
    r.fail("card vertex count", std::to_string(vertices) + " is not 3 per triangle");
  s.cardPositions = r.array<float>(uint64_t(vertices) * 3, "card positions");
  s.cardUvs = r.array<float>(uint64_t(vertices) * 2, "card UVs");
  const uint32_t geometries = r.u32("environment geometry count");
  for (uint32_t g = 0; g < geometries; ++g) {
    const std::string field = "environment geometry " + std::to_string(g);
    const uint32_t n = r.u32(field + " vertex count");
    if (n % 3) r.fail(field, std::to_string(n) + " vertices are not 3 per triangle");
    s.environment.push_back(r.array<float>(uint64_t(n) * 3, field + " positions"));
  }
  s.usage = r.counted<VkMicromapUsageEXT>("micromap usage");
  s.triangles = r.counted<VkMicromapTriangleEXT>("micromap triangles");
  s.data = r.counted<uint8_t>("micromap data");
  const uint32_t type = r.u32("micromap index type");
  if (type != VK_INDEX_TYPE_UINT16 && type != VK_INDEX_TYPE_UINT32)
    r.fail("micromap index type", std::to_string(type) + " is neither UINT16 (0) nor UINT32 (1)");
  s.indexType = VkIndexType(type);
  s.indices = r.counted<uint8_t>("micromap indices");
  const uint64_t want = uint64_t(s.cardTriangles()) * (type == VK_INDEX_TYPE_UINT16 ? 2 : 4);
  if (s.indices.size() != want)
    r.fail("micromap indices", std::to_string(s.indices.size()) +
                                   " bytes, one index per card "
                                   "triangle needs " +
                                   std::to_string(want));
  r.start = r.at;
  if (r.at != r.bytes.size())
    r.fail("end", std::to_string(r.bytes.size() - r.at) + " bytes after the last field");
  return s;
}

}  // namespace foliage
