#include "gltf_validate.h"

#include <cctype>
#include <cstring>
#include <string>
#include <vector>

#include "ommx/assets/gltf_micromap.h"

namespace ommx::gltf_detail {
namespace {

using json = nlohmann::json;

struct Invalid {
  std::string message;
};
[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw Invalid{path + ": " + what};
}

std::string at(const std::string& path, const char* key) {
  return path.empty() ? key : path + "." + key;
}
std::string at(const std::string& path, size_t i) { return path + "[" + std::to_string(i) + "]"; }

// Deeper nesting than any real asset has: tinygltf converts extensions and
// extras recursively, so unbounded nesting would overflow its stack.
constexpr size_t kMaxDepth = 64;

void checkDepth(const json& doc) {
  std::vector<std::pair<const json*, size_t>> stack{{&doc, 0}};
  while (!stack.empty()) {
    auto [v, depth] = stack.back();
    stack.pop_back();
    if (!v->is_structured()) continue;
    if (depth >= kMaxDepth)
      fail("glTF", "nested deeper than " + std::to_string(kMaxDepth) + " levels");
    for (const json& child : *v) stack.push_back({&child, depth + 1});
  }
}

int componentBytes(int64_t componentType) {
  switch (componentType) {
    case 5120:  // BYTE
    case 5121:  // UNSIGNED_BYTE
      return 1;
    case 5122:  // SHORT
    case 5123:  // UNSIGNED_SHORT
      return 2;
    case 5125:  // UNSIGNED_INT
    case 5126:  // FLOAT
      return 4;
    default:
      return 0;
  }
}
// Components per element and, for matrices, columns (each padded to 4 bytes).
bool elementShape(const std::string& type, uint32_t& components, uint32_t& columns) {
  static const std::pair<const char*, std::pair<uint32_t, uint32_t>> kTypes[] = {
      {"SCALAR", {1, 0}}, {"VEC2", {2, 0}}, {"VEC3", {3, 0}}, {"VEC4", {4, 0}},
      {"MAT2", {4, 2}},   {"MAT3", {9, 3}}, {"MAT4", {16, 4}}};
  for (const auto& [name, shape] : kTypes)
    if (type == name) return components = shape.first, columns = shape.second, true;
  return false;
}

// The decoded length of a base64 data URI's payload, after checking it.
uint64_t base64Length(std::string_view payload, const std::string& path) {
  size_t n = payload.size();
  size_t padding = 0;
  while (n > 0 && payload[n - 1] == '=' && padding < 2) --n, ++padding;
  for (size_t i = 0; i < n; ++i) {
    const char c = payload[i];
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '/'))
      fail(path, "character " + std::to_string(i) + " of the base64 data is not base64");
  }
  if (n % 4 == 1) fail(path, "the base64 data ends in the middle of a byte");
  return uint64_t(n) * 6 / 8;
}

// Checks a data URI's form; returns the decoded length.
uint64_t dataUri(const std::string& uri, const std::string& path,
                 std::initializer_list<const char*> mimeTypes) {
  const size_t comma = uri.find(',');
  if (comma == std::string::npos) fail(path, "a data URI needs a ','");
  const std::string header = uri.substr(5, comma - 5);
  bool known = false;
  std::string expected;
  for (const char* m : mimeTypes) {
    if (header == std::string(m) + ";base64") known = true;
    expected += std::string(expected.empty() ? "" : ", ") + "data:" + m + ";base64,";
  }
  if (!known) fail(path, "a data URI must start with one of " + expected);
  const uint64_t length = base64Length(std::string_view(uri).substr(comma + 1), path);
  if (length == 0) fail(path, "the data URI holds no data");
  return length;
}

class Validator {
 public:
  Validator(const json& doc, bool glb, uint64_t binBytes)
      : doc_(doc), glb_(glb), binBytes_(binBytes) {}

  void run() {
    if (!doc_.is_object()) fail("glTF", "the document must be a JSON object");
    checkDepth(doc_);
    const json& asset = need(doc_, "asset", "");
    if (!asset.is_object()) fail("asset", "expected an object");
    if (!need(asset, "version", "asset").is_string()) fail("asset.version", "expected a string");
    for (const char* list :
         {"accessors", "animations", "buffers", "bufferViews", "cameras", "images", "materials",
          "meshes", "nodes", "samplers", "scenes", "skins", "textures"})
      if (const json* a = find(doc_, list)) {
        if (!a->is_array()) fail(list, "expected an array");
        for (size_t i = 0; i < a->size(); ++i)
          if (!(*a)[i].is_object()) fail(at(list, i), "expected an object");
      }
    for (const char* list : {"extensionsUsed", "extensionsRequired"})
      if (const json* a = find(doc_, list)) strings(*a, list);
    reference(doc_, "scene", "", "scenes");

    each("buffers", [&](const json& o, const std::string& p, size_t i) { buffer(o, p, i); });
    each("bufferViews", [&](const json& o, const std::string& p, size_t) { bufferView(o, p); });
    each("accessors", [&](const json& o, const std::string& p, size_t) { accessor(o, p); });
    each("images", [&](const json& o, const std::string& p, size_t) { image(o, p); });
    each("samplers", [&](const json& o, const std::string& p, size_t) { sampler(o, p); });
    each("textures", [&](const json& o, const std::string& p, size_t) {
      reference(o, "sampler", p, "samplers");
      reference(o, "source", p, "images");
    });
    each("materials", [&](const json& o, const std::string& p, size_t) { material(o, p); });
    each("meshes", [&](const json& o, const std::string& p, size_t) { mesh(o, p); });
    each("nodes", [&](const json& o, const std::string& p, size_t i) { node(o, p, i); });
    each("scenes", [&](const json& o, const std::string& p, size_t) {
      if (const json* n = find(o, "nodes")) references(*n, at(p, "nodes"), "nodes");
    });
    each("skins", [&](const json& o, const std::string& p, size_t) {
      reference(o, "inverseBindMatrices", p, "accessors");
      reference(o, "skeleton", p, "nodes");
      references(need(o, "joints", p), at(p, "joints"), "nodes");
    });
    each("animations", [&](const json& o, const std::string& p, size_t) { animation(o, p); });
    each("cameras", [&](const json& o, const std::string& p, size_t) { camera(o, p); });
    micromapExtension();
  }

 private:
  static const json* find(const json& o, const char* key) {
    auto it = o.find(key);
    return it == o.end() ? nullptr : &*it;
  }
  static const json& need(const json& o, const char* key, const std::string& path) {
    const json* v = find(o, key);
    if (!v) fail(path.empty() ? "glTF" : path, std::string("missing \"") + key + "\"");
    return *v;
  }
  // The array `key` of `o`, which `path` needs, each element an object:
  // f(element, its path) is called on each in order, after its check.
  template <class F>
  static const json& objects(const json& o, const char* key, const std::string& path, F f) {
    const json& a = need(o, key, path);
    if (!a.is_array()) fail(at(path, key), "expected an array");
    for (size_t i = 0; i < a.size(); ++i) {
      const std::string ep = at(at(path, key), i);
      if (!a[i].is_object()) fail(ep, "expected an object");
      f(a[i], ep);
    }
    return a;
  }
  size_t count(const char* list) const {
    const json* a = find(doc_, list);
    return a ? a->size() : 0;
  }
  template <class F>
  void each(const char* list, F f) const {
    if (const json* a = find(doc_, list))
      for (size_t i = 0; i < a->size(); ++i) f((*a)[i], at(list, i), i);
  }

  // glTF integers: JSON integers (never 3.5, and never 3.0, which tinygltf
  // would ignore), inside [lo, hi].
  static uint64_t integer(const json& v, const std::string& path, uint64_t lo, uint64_t hi) {
    if (v.is_number_float()) fail(path, "expected an integer, got " + v.dump());
    if (!v.is_number_integer()) fail(path, "expected an integer");
    if (v.is_number_integer() && !v.is_number_unsigned())
      fail(path, std::to_string(v.get<int64_t>()) + " is negative");
    const uint64_t u = v.get<uint64_t>();
    if (u < lo || u > hi)
      fail(path,
           std::to_string(u) + " is outside " + std::to_string(lo) + ".." + std::to_string(hi));
    return u;
  }
  static uint64_t optionalInteger(const json& o, const char* key, const std::string& path,
                                  uint64_t lo, uint64_t hi, uint64_t fallback) {
    const json* v = find(o, key);
    return v ? integer(*v, at(path, key), lo, hi) : fallback;
  }
  static void oneOf(const json& o, const char* key, const std::string& path,
                    std::initializer_list<uint64_t> allowed) {
    const json* v = find(o, key);
    if (!v) return;
    const uint64_t x = integer(*v, at(path, key), 0, UINT32_MAX);
    std::string list;
    for (uint64_t a : allowed) {
      if (a == x) return;
      list += (list.empty() ? "" : ", ") + std::to_string(a);
    }
    fail(at(path, key), std::to_string(x) + " is not one of " + list);
  }
  static void number(const json& v, const std::string& path, double lo, double hi) {
    if (!v.is_number()) fail(path, "expected a number");
    const double d = v.get<double>();
    if (!(d >= lo && d <= hi))
      fail(path, v.dump() + " is outside " + json(lo).dump() + ".." + json(hi).dump());
  }
  static void numbers(const json& o, const char* key, const std::string& path, size_t n,
                      double lo = -1e300, double hi = 1e300) {
    const json* v = find(o, key);
    if (!v) return;
    if (!v->is_array() || (n && v->size() != n))
      fail(at(path, key), n ? "expected an array of " + std::to_string(n) + " numbers"
                            : "expected an array of numbers");
    for (size_t i = 0; i < v->size(); ++i) number((*v)[i], at(at(path, key), i), lo, hi);
  }
  static void strings(const json& v, const std::string& path) {
    if (!v.is_array()) fail(path, "expected an array of strings");
    for (size_t i = 0; i < v.size(); ++i)
      if (!v[i].is_string()) fail(at(path, i), "expected a string");
  }
  static void boolean(const json& o, const char* key, const std::string& path) {
    if (const json* v = find(o, key); v && !v->is_boolean())
      fail(at(path, key), "expected true or false");
  }
  static const std::string* string(const json& o, const char* key, const std::string& path) {
    const json* v = find(o, key);
    if (!v) return nullptr;
    if (!v->is_string()) fail(at(path, key), "expected a string");
    return v->get_ptr<const std::string*>();
  }
  static void enumeration(const json& o, const char* key, const std::string& path,
                          std::initializer_list<const char*> allowed) {
    const std::string* s = string(o, key, path);
    if (!s) return;
    std::string list;
    for (const char* a : allowed) {
      if (*s == a) return;
      list += std::string(list.empty() ? "" : ", ") + a;
    }
    fail(at(path, key), "\"" + *s + "\" is not one of " + list);
  }

  // An index into a top-level array; -1 when absent.
  int64_t index(const json& v, const std::string& path, const char* list) const {
    const size_t n = count(list);
    if (v.is_number_integer() && v.is_number_unsigned() && v.get<uint64_t>() >= n)
      fail(path, std::to_string(v.get<uint64_t>()) + " does not exist (" + std::to_string(n) + " " +
                     list + ")");
    return int64_t(integer(v, path, 0, INT32_MAX));
  }
  int64_t reference(const json& o, const char* key, const std::string& path,
                    const char* list) const {
    const json* v = find(o, key);
    return v ? index(*v, at(path, key), list) : -1;
  }
  void references(const json& v, const std::string& path, const char* list) const {
    if (!v.is_array()) fail(path, "expected an array of indices");
    for (size_t i = 0; i < v.size(); ++i) index(v[i], at(path, i), list);
  }

  uint64_t bufferLength(size_t i) const { return doc_["buffers"][i]["byteLength"].get<uint64_t>(); }
  const json& view(size_t i) const { return doc_["bufferViews"][i]; }
  uint64_t viewLength(size_t i) const { return view(i)["byteLength"].get<uint64_t>(); }
  uint64_t viewOffset(size_t i) const {
    const json* v = find(view(i), "byteOffset");
    return v ? v->get<uint64_t>() : 0;
  }
  uint64_t viewStride(size_t i) const {
    const json* v = find(view(i), "byteStride");
    return v ? v->get<uint64_t>() : 0;
  }

  void buffer(const json& o, const std::string& p, size_t i) const {
    // tinygltf holds a whole buffer in memory; 2^32 bytes is far beyond any
    // GLB (its length field is 32 bits) and any sensible asset.
    const uint64_t length = integer(need(o, "byteLength", p), at(p, "byteLength"), 1, UINT32_MAX);
    const std::string* uri = string(o, "uri", p);
    if (!uri) {
      if (!glb_) fail(p, "missing \"uri\" (only a .glb buffer may use the BIN chunk)");
      if (i != 0) fail(p, "missing \"uri\" (only buffers[0] may use the BIN chunk)");
      if (!hasBin()) fail(p, "no \"uri\" and the .glb has no BIN chunk");
      if (length > binBytes_)
        fail(at(p, "byteLength"), std::to_string(length) + " is more than the " +
                                      std::to_string(binBytes_) + "-byte BIN chunk");
      return;
    }
    if (uri->rfind("data:", 0) == 0) {
      const uint64_t decoded =
          dataUri(*uri, at(p, "uri"), {"application/octet-stream", "application/gltf-buffer"});
      if (decoded != length)
        fail(at(p, "uri"), "the data URI holds " + std::to_string(decoded) +
                               " bytes, but byteLength is " + std::to_string(length));
    } else if (uri->empty()) {
      fail(at(p, "uri"), "empty");
    }
  }
  bool hasBin() const { return glb_ && binBytes_ > 0; }

  void bufferView(const json& o, const std::string& p) const {
    const int64_t b = index(need(o, "buffer", p), at(p, "buffer"), "buffers");
    const uint64_t offset = optionalInteger(o, "byteOffset", p, 0, UINT32_MAX, 0);
    const uint64_t length = integer(need(o, "byteLength", p), at(p, "byteLength"), 1, UINT32_MAX);
    if (const json* s = find(o, "byteStride")) {
      const uint64_t stride = integer(*s, at(p, "byteStride"), 4, 252);
      if (stride % 4) fail(at(p, "byteStride"), std::to_string(stride) + " is not a multiple of 4");
    }
    oneOf(o, "target", p, {34962, 34963});
    const uint64_t size = bufferLength(size_t(b));
    if (offset + length > size)  // both below 2^32: no overflow
      fail(p, "[" + std::to_string(offset) + ", " + std::to_string(offset + length) +
                  ") lies outside the " + std::to_string(size) + "-byte buffer " +
                  std::to_string(b));
  }

  void accessor(const json& o, const std::string& p) const {
    const uint64_t componentType =
        integer(need(o, "componentType", p), at(p, "componentType"), 0, UINT32_MAX);
    const int component = componentBytes(int64_t(componentType));
    if (!component)
      fail(at(p, "componentType"),
           std::to_string(componentType) + " is not one of 5120, 5121, 5122, 5123, 5125, 5126");
    const uint64_t count = integer(need(o, "count", p), at(p, "count"), 1, UINT32_MAX);
    const std::string* type = string(o, "type", p);
    if (!type) fail(p, "missing \"type\"");
    uint32_t components = 0, columns = 0;
    if (!elementShape(*type, components, columns))
      fail(at(p, "type"), "\"" + *type + "\" is not SCALAR, VEC2, VEC3, VEC4, MAT2, MAT3 or MAT4");
    boolean(o, "normalized", p);
    numbers(o, "min", p, components);
    numbers(o, "max", p, components);
    // Matrix columns start on 4-byte boundaries.
    const uint64_t element =
        columns ? uint64_t(columns) * ((uint64_t(components / columns) * component + 3) / 4 * 4)
                : uint64_t(components) * component;
    const uint64_t offset = optionalInteger(o, "byteOffset", p, 0, UINT32_MAX, 0);
    const int64_t v = reference(o, "bufferView", p, "bufferViews");
    if (v < 0) {
      if (find(o, "byteOffset")) fail(at(p, "byteOffset"), "given without a bufferView");
    } else {
      if (offset % component)
        fail(at(p, "byteOffset"), std::to_string(offset) + " is not a multiple of the " +
                                      std::to_string(component) + "-byte component size");
      if ((viewOffset(size_t(v)) + offset) % component)
        fail(at(p, "byteOffset"), "bufferViews[" + std::to_string(v) + "].byteOffset + " +
                                      std::to_string(offset) + " is not a multiple of the " +
                                      std::to_string(component) + "-byte component size");
      const uint64_t stride = viewStride(size_t(v));
      if (stride && stride < element)
        fail(p, "bufferViews[" + std::to_string(v) + "].byteStride " + std::to_string(stride) +
                    " is less than the " + std::to_string(element) + "-byte element");
      if (stride % component)
        fail(p, "bufferViews[" + std::to_string(v) + "].byteStride " + std::to_string(stride) +
                    " is not a multiple of the component size");
      if (!rangeFits(offset, count, stride ? stride : element, element, viewLength(size_t(v))))
        fail(p, std::to_string(count) + " elements of " + std::to_string(element) +
                    " bytes from byteOffset " + std::to_string(offset) +
                    " run past the end of the " + std::to_string(viewLength(size_t(v))) +
                    "-byte bufferViews[" + std::to_string(v) + "]");
    }
    if (const json* s = find(o, "sparse")) {
      const std::string sp = at(p, "sparse");
      if (!s->is_object()) fail(sp, "expected an object");
      const uint64_t n = integer(need(*s, "count", sp), at(sp, "count"), 1, count);
      const json& idx = need(*s, "indices", sp);
      const std::string ip = at(sp, "indices");
      if (!idx.is_object()) fail(ip, "expected an object");
      const int64_t iv = index(need(idx, "bufferView", ip), at(ip, "bufferView"), "bufferViews");
      const uint64_t it =
          integer(need(idx, "componentType", ip), at(ip, "componentType"), 0, UINT32_MAX);
      if (it != 5121 && it != 5123 && it != 5125)
        fail(at(ip, "componentType"), std::to_string(it) + " is not one of 5121, 5123, 5125");
      const uint64_t io = optionalInteger(idx, "byteOffset", ip, 0, UINT32_MAX, 0);
      if (!rangeFits(io, n, uint64_t(componentBytes(int64_t(it))),
                     uint64_t(componentBytes(int64_t(it))), viewLength(size_t(iv))))
        fail(ip, "the sparse indices run past the end of bufferViews[" + std::to_string(iv) + "]");
      const json& val = need(*s, "values", sp);
      const std::string vp = at(sp, "values");
      if (!val.is_object()) fail(vp, "expected an object");
      const int64_t vv = index(need(val, "bufferView", vp), at(vp, "bufferView"), "bufferViews");
      const uint64_t vo = optionalInteger(val, "byteOffset", vp, 0, UINT32_MAX, 0);
      if (!rangeFits(vo, n, element, element, viewLength(size_t(vv))))
        fail(vp, "the sparse values run past the end of bufferViews[" + std::to_string(vv) + "]");
    }
  }

  void image(const json& o, const std::string& p) const {
    const std::string* uri = string(o, "uri", p);
    const bool view = find(o, "bufferView") != nullptr;
    if (uri && view) fail(p, "give \"uri\" or \"bufferView\", not both");
    if (!uri && !view) fail(p, "needs \"uri\" or \"bufferView\"");
    enumeration(o, "mimeType", p, {"image/png", "image/jpeg"});
    if (view) {
      reference(o, "bufferView", p, "bufferViews");
      if (!find(o, "mimeType")) fail(p, "an image in a bufferView needs a \"mimeType\"");
    } else if (uri->rfind("data:", 0) == 0) {
      dataUri(*uri, at(p, "uri"), {"image/png", "image/jpeg"});
    } else if (uri->empty()) {
      fail(at(p, "uri"), "empty");
    }
  }

  static void sampler(const json& o, const std::string& p) {
    oneOf(o, "magFilter", p, {9728, 9729});
    oneOf(o, "minFilter", p, {9728, 9729, 9984, 9985, 9986, 9987});
    oneOf(o, "wrapS", p, {33071, 33648, 10497});
    oneOf(o, "wrapT", p, {33071, 33648, 10497});
  }

  void textureInfo(const json& o, const char* key, const std::string& path) const {
    const json* t = find(o, key);
    if (!t) return;
    const std::string p = at(path, key);
    if (!t->is_object()) fail(p, "expected an object");
    index(need(*t, "index", p), at(p, "index"), "textures");
    optionalInteger(*t, "texCoord", p, 0, INT32_MAX, 0);
    if (const json* s = find(*t, "scale")) number(*s, at(p, "scale"), -1e300, 1e300);
    if (const json* s = find(*t, "strength")) number(*s, at(p, "strength"), 0, 1);
  }

  void material(const json& o, const std::string& p) const {
    if (const json* pbr = find(o, "pbrMetallicRoughness")) {
      const std::string pp = at(p, "pbrMetallicRoughness");
      if (!pbr->is_object()) fail(pp, "expected an object");
      numbers(*pbr, "baseColorFactor", pp, 4, 0, 1);
      textureInfo(*pbr, "baseColorTexture", pp);
      textureInfo(*pbr, "metallicRoughnessTexture", pp);
      if (const json* f = find(*pbr, "metallicFactor")) number(*f, at(pp, "metallicFactor"), 0, 1);
      if (const json* f = find(*pbr, "roughnessFactor"))
        number(*f, at(pp, "roughnessFactor"), 0, 1);
    }
    for (const char* t : {"normalTexture", "occlusionTexture", "emissiveTexture"})
      textureInfo(o, t, p);
    numbers(o, "emissiveFactor", p, 3, 0, 1);
    enumeration(o, "alphaMode", p, {"OPAQUE", "MASK", "BLEND"});
    if (const json* c = find(o, "alphaCutoff")) number(*c, at(p, "alphaCutoff"), 0, 1e300);
    boolean(o, "doubleSided", p);
  }

  void attributes(const json& a, const std::string& p) const {
    if (!a.is_object()) fail(p, "expected an object of accessor indices");
    for (auto it = a.begin(); it != a.end(); ++it)
      index(it.value(), p + "." + it.key(), "accessors");
  }

  // The spec gives all attributes of a primitive the same count; the baker
  // and the micromap reader count triangles from different ones.
  void sameCounts(const json& a, const std::string& p) const {
    const json* first = nullptr;
    std::string firstName;
    for (auto it = a.begin(); it != a.end(); ++it) {
      const json& acc = doc_["accessors"][it.value().get<size_t>()];
      if (!first) {
        first = &acc, firstName = it.key();
      } else if (acc["count"] != (*first)["count"]) {
        fail(p, "attributes differ in count (" + firstName + " " + (*first)["count"].dump() + ", " +
                    it.key() + " " + acc["count"].dump() + ")");
      }
    }
  }

  void mesh(const json& o, const std::string& p) const {
    const json& prims = need(o, "primitives", p);
    if (!prims.is_array() || prims.empty()) fail(at(p, "primitives"), "expected a non-empty array");
    for (size_t i = 0; i < prims.size(); ++i) {
      const json& prim = prims[i];
      const std::string pp = at(at(p, "primitives"), i);
      if (!prim.is_object()) fail(pp, "expected an object");
      attributes(need(prim, "attributes", pp), at(pp, "attributes"));
      sameCounts(prim["attributes"], at(pp, "attributes"));
      reference(prim, "indices", pp, "accessors");
      reference(prim, "material", pp, "materials");
      optionalInteger(prim, "mode", pp, 0, 6, 4);
      if (const json* t = find(prim, "targets")) {
        if (!t->is_array()) fail(at(pp, "targets"), "expected an array");
        for (size_t k = 0; k < t->size(); ++k) attributes((*t)[k], at(at(pp, "targets"), k));
      }
    }
    numbers(o, "weights", p, 0);
  }

  void node(const json& o, const std::string& p, size_t self) const {
    reference(o, "camera", p, "cameras");
    reference(o, "skin", p, "skins");
    reference(o, "mesh", p, "meshes");
    if (const json* c = find(o, "children")) {
      references(*c, at(p, "children"), "nodes");
      for (size_t i = 0; i < c->size(); ++i)
        if ((*c)[i].get<uint64_t>() == self) fail(at(at(p, "children"), i), "a node's own index");
    }
    numbers(o, "matrix", p, 16);
    numbers(o, "rotation", p, 4);
    numbers(o, "scale", p, 3);
    numbers(o, "translation", p, 3);
    numbers(o, "weights", p, 0);
  }

  void animation(const json& o, const std::string& p) const {
    const json& samplers = objects(o, "samplers", p, [&](const json& s, const std::string& sp) {
      index(need(s, "input", sp), at(sp, "input"), "accessors");
      index(need(s, "output", sp), at(sp, "output"), "accessors");
      enumeration(s, "interpolation", sp, {"LINEAR", "STEP", "CUBICSPLINE"});
    });
    objects(o, "channels", p, [&](const json& c, const std::string& cp) {
      integer(need(c, "sampler", cp), at(cp, "sampler"), 0,
              samplers.empty() ? 0 : samplers.size() - 1);
      if (samplers.empty()) fail(at(cp, "sampler"), "the animation has no samplers");
      const json& target = need(c, "target", cp);
      if (!target.is_object()) fail(at(cp, "target"), "expected an object");
      reference(target, "node", at(cp, "target"), "nodes");
      if (!string(target, "path", at(cp, "target"))) fail(at(cp, "target"), "missing \"path\"");
    });
  }

  static void camera(const json& o, const std::string& p) {
    enumeration(o, "type", p, {"perspective", "orthographic"});
    const std::string* type = string(o, "type", p);
    if (!type) fail(p, "missing \"type\"");
    const json& c = need(o, type->c_str(), p);
    if (!c.is_object()) fail(at(p, type->c_str()), "expected an object");
  }

  // EXT_mesh_opacity_micromap: tinygltf stores extension integers as int
  // (4294967296 would read as 0), so its integers are checked here; the
  // meaning of each (records against usage counts, indices against
  // micromaps) is checked by readGltfMicromaps.
  void micromapExtension() const {
    if (const json* e = find(doc_, "extensions"); e && e->is_object())
      if (const json* ext = find(*e, kGltfExtension)) {
        const std::string p = std::string("extensions.") + kGltfExtension;
        if (!ext->is_object()) fail(p, "expected an object");
        objects(*ext, "micromaps", p, [&](const json& map, const std::string& mp) {
          index(need(map, "data", mp), at(mp, "data"), "bufferViews");
          index(need(map, "triangles", mp), at(mp, "triangles"), "bufferViews");
          for (const char* key : {"usageCounts", "usageLevels", "usageFormats"}) {
            const json& a = need(map, key, mp);
            if (!a.is_array()) fail(at(mp, key), "expected an array of integers");
            for (size_t k = 0; k < a.size(); ++k) integer(a[k], at(at(mp, key), k), 0, INT32_MAX);
          }
        });
      }
    each("meshes", [&](const json& m, const std::string& mp, size_t) {
      const json& prims = m["primitives"];
      for (size_t i = 0; i < prims.size(); ++i) {
        const json* e = find(prims[i], "extensions");
        if (!e || !e->is_object()) continue;
        const json* ext = find(*e, kGltfExtension);
        if (!ext) continue;
        const std::string p =
            at(at(mp, "primitives"), i) + ".extensions." + std::string(kGltfExtension);
        if (!ext->is_object()) fail(p, "expected an object");
        index(need(*ext, "micromapIndices", p), at(p, "micromapIndices"), "accessors");
        optionalInteger(*ext, "micromap", p, 0, INT32_MAX, 0);
        optionalInteger(*ext, "micromapBaseTriangle", p, 0, INT32_MAX, 0);
      }
    });
  }

  const json& doc_;
  bool glb_;
  uint64_t binBytes_;
};

uint32_t word(std::span<const uint8_t> b, size_t at) {
  uint32_t w;
  std::memcpy(&w, b.data() + at, 4);
  return w;  // glTF is little-endian, as is every host ommx builds for
}

}  // namespace

Result<GlbChunks> splitGlb(std::span<const uint8_t> bytes) {
  if (bytes.size() < 12)
    return Status::error("glb: " + std::to_string(bytes.size()) +
                         " bytes, shorter than the 12-byte header");
  if (std::memcmp(bytes.data(), "glTF", 4) != 0)
    return Status::error("glb: the file does not start with the magic \"glTF\"");
  if (word(bytes, 4) != 2)
    return Status::error("glb: version " + std::to_string(word(bytes, 4)) + ", expected 2");
  const uint64_t length = word(bytes, 8);
  if (length != bytes.size())
    return Status::error("glb: the header's length is " + std::to_string(length) +
                         " bytes, but the file has " + std::to_string(bytes.size()) +
                         (length > bytes.size() ? " (truncated)" : ""));
  GlbChunks out;
  uint64_t pos = 12;
  for (int chunk = 0; pos < length; ++chunk) {
    const std::string name = "glb: chunk " + std::to_string(chunk);
    if (length - pos < 8)
      return Status::error(name + " at byte " + std::to_string(pos) +
                           ": truncated inside the 8-byte chunk header");
    const uint64_t size = word(bytes, size_t(pos)), type = word(bytes, size_t(pos) + 4);
    if (size > length - pos - 8)
      return Status::error(name + " at byte " + std::to_string(pos) + ": its length " +
                           std::to_string(size) + " runs past the end of the file (" +
                           std::to_string(length - pos - 8) + " bytes left)");
    if (size % 4)
      return Status::error(name + ": its length " + std::to_string(size) +
                           " is not a multiple of 4");
    const auto data = bytes.subspan(size_t(pos) + 8, size_t(size));
    if (chunk == 0) {
      if (type != 0x4E4F534A) return Status::error(name + ": the first chunk must be JSON");
      if (size == 0) return Status::error(name + ": the JSON chunk is empty");
      out.json = std::string_view(reinterpret_cast<const char*>(data.data()), data.size());
    } else if (chunk == 1 && type == 0x004E4942) {
      out.bin = data, out.hasBin = true;
    } else if (type == 0x4E4F534A || type == 0x004E4942) {
      return Status::error(name + ": a second " + (type == 0x4E4F534A ? "JSON" : "BIN") +
                           " chunk (only chunk 1 may be BIN)");
    }  // chunks of other types are skipped, as the spec asks
    pos += 8 + size;
  }
  if (out.json.empty()) return Status::error("glb: no JSON chunk");
  return out;
}

Status validateGltfJson(const nlohmann::json& doc, bool glb, uint64_t binBytes) {
  try {
    Validator(doc, glb, binBytes).run();
  } catch (const Invalid& e) {
    return Status::error(e.message);
  } catch (const std::exception& e) {  // a check that assumed a checked value: a bug here
    return Status::error(std::string("glTF: ") + e.what());
  }
  return {};
}

}  // namespace ommx::gltf_detail
