#include "ommx/trace/scene_json.h"

#include <nlohmann/json.hpp>

#include <map>

#include "ommx/core/opacity_rules.h"

namespace ommx {
namespace {

using json = nlohmann::json;

// Thrown inside the parser only; parseSceneJson turns it into a Status.
struct JsonError {
  std::string message;
};

class Reader {
 public:
  Reader(const json& j, std::string path) : j_(j), path_(std::move(path)) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw JsonError{(path_.empty() ? "scene" : path_) + ": " + what};
  }
  const json& value() const { return j_; }
  const std::string& path() const { return path_; }

  bool has(const char* key) const {
    return j_.is_object() && j_.contains(key) && !j_.at(key).is_null();
  }
  Reader at(const char* key) const {
    if (!j_.is_object()) fail("expected an object");
    if (!j_.contains(key)) fail(std::string("missing \"") + key + "\"");
    return Reader(j_.at(key), path_.empty() ? key : path_ + "." + key);
  }
  Reader at(size_t i) const { return Reader(j_.at(i), path_ + "[" + std::to_string(i) + "]"); }
  size_t size() const {
    if (!j_.is_array()) fail("expected an array");
    return j_.size();
  }
  double number() const {
    if (!j_.is_number()) fail("expected a number");
    return j_.get<double>();
  }
  int64_t integer(int64_t lo, int64_t hi) const {
    if (!j_.is_number_integer()) fail("expected an integer");
    const int64_t v = j_.get<int64_t>();
    if (v < lo || v > hi)
      fail(std::to_string(v) + " is outside " + std::to_string(lo) + ".." + std::to_string(hi));
    return v;
  }
  bool boolean() const {
    if (!j_.is_boolean()) fail("expected true or false");
    return j_.get<bool>();
  }
  std::string string() const {
    if (!j_.is_string()) fail("expected a string");
    return j_.get<std::string>();
  }
  template <size_t N>
  std::array<float, N> floats() const {
    if (!j_.is_array() || j_.size() != N)
      fail("expected an array of " + std::to_string(N) + " numbers");
    std::array<float, N> out;
    for (size_t i = 0; i < N; ++i) out[i] = float(at(i).number());
    return out;
  }
  uint32_t flags(const std::map<std::string, uint32_t>& names) const {
    uint32_t out = 0;
    for (size_t i = 0; i < size(); ++i) {
      const std::string n = at(i).string();
      auto it = names.find(n);
      if (it == names.end()) at(i).fail("unknown flag \"" + n + "\"");
      out |= it->second;
    }
    return out;
  }

 private:
  const json& j_;
  std::string path_;
};

const std::map<std::string, uint32_t> kBuildFlags = {
    {"ALLOW_OPACITY_MICROMAP_UPDATE", kBuildAllowOpacityMicromapUpdate},
    {"ALLOW_DISABLE_OPACITY_MICROMAPS", kBuildAllowDisableOpacityMicromaps},
    {"MICROMAP_LOSSY", kBuildMicromapLossy},
    {"ALLOW_UPDATE", VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_UPDATE_BIT_KHR},
    {"ALLOW_COMPACTION", VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_COMPACTION_BIT_KHR},
    {"PREFER_FAST_TRACE", VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR},
    {"PREFER_FAST_BUILD", VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_BUILD_BIT_KHR},
};
const std::map<std::string, uint32_t> kInstanceFlags = {
    {"TRIANGLE_FACING_CULL_DISABLE", kInstanceTriangleFacingCullDisable},
    {"TRIANGLE_FLIP_FACING", kInstanceTriangleFlipFacing},
    {"FORCE_OPAQUE", kInstanceForceOpaque},
    {"FORCE_NO_OPAQUE", kInstanceForceNoOpaque},
    {"FORCE_OPACITY_MICROMAP_2_STATE", kInstanceForceOpacityMicromap2State},
    {"DISABLE_OPACITY_MICROMAPS", kInstanceDisableOpacityMicromaps},
};
const std::map<std::string, uint32_t> kRayFlags = {
    {"OPAQUE", kRayOpaque},
    {"NO_OPAQUE", kRayNoOpaque},
    {"TERMINATE_ON_FIRST_HIT", kRayTerminateOnFirstHit},
    {"SKIP_CLOSEST_HIT_SHADER", kRaySkipClosestHitShader},
    {"CULL_BACK_FACING_TRIANGLES", kRayCullBackFacingTriangles},
    {"CULL_FRONT_FACING_TRIANGLES", kRayCullFrontFacingTriangles},
    {"CULL_OPAQUE", kRayCullOpaque},
    {"CULL_NO_OPAQUE", kRayCullNoOpaque},
    {"SKIP_TRIANGLES", kRaySkipTriangles},
    {"SKIP_AABBS", kRaySkipAabbs},
    {"FORCE_OPACITY_MICROMAP_2_STATE", kRayForceOpacityMicromap2State},
};

Micromap readMicromap(const Reader& r) {
  const bool lossy = r.has("lossy") && r.at("lossy").boolean();
  std::vector<MicromapTriangleKHR> records;
  std::vector<uint8_t> data;
  if (r.has("triangles")) {
    if (r.has("triangleArray")) r.fail("give either \"triangles\" or \"triangleArray\", not both");
    const Reader tris = r.at("triangles");
    for (size_t i = 0; i < tris.size(); ++i) {
      const Reader t = tris.at(i);
      const uint32_t level = uint32_t(t.at("subdivisionLevel").integer(0, 15));
      const uint32_t format = uint32_t(t.at("format").integer(1, 2));
      const std::string states = t.at("states").string();
      const uint64_t count = microTriangleCount(level);
      if (states.size() != count)
        t.at("states").fail(std::to_string(states.size()) + " states for a level-" +
                            std::to_string(level) + " triangle, which has " +
                            std::to_string(count));
      const uint64_t offset = data.size();
      data.resize(offset + triangleDataSize(level, format), 0);
      for (uint64_t k = 0; k < count; ++k) {
        const int s = states[k] - '0';
        if (s < 0 || s > (format == kFormat4State ? 3 : 1))
          t.at("states").fail(
              "character " + std::to_string(k) + " ('" + states[k] + "') is not a " +
              (format == kFormat4State ? "4-state digit 0..3" : "2-state digit 0..1"));
        encodeState(data.data(), offset, format, uint32_t(k), MicromapState(s));
      }
      records.push_back({uint32_t(offset), uint16_t(level), uint16_t(format)});
    }
  } else if (r.has("triangleArray")) {
    const Reader tris = r.at("triangleArray");
    for (size_t i = 0; i < tris.size(); ++i) {
      const Reader t = tris.at(i);
      records.push_back({uint32_t(t.at("dataOffset").integer(0, UINT32_MAX)),
                         uint16_t(t.at("subdivisionLevel").integer(0, 0xFFFF)),
                         uint16_t(t.at("format").integer(0, 0xFFFF))});
    }
    const std::string hex = r.at("data").string();
    if (hex.size() % 2) r.at("data").fail("odd number of hex digits");
    for (size_t i = 0; i < hex.size(); i += 2) {
      auto digit = [&](char c) -> int {
        if (c >= '0' && c <= '9') return c - '0';
        if (c >= 'a' && c <= 'f') return c - 'a' + 10;
        if (c >= 'A' && c <= 'F') return c - 'A' + 10;
        r.at("data").fail("'" + std::string(1, c) + "' at " + std::to_string(i) +
                          " is not a hex digit");
      };
      data.push_back(uint8_t(digit(hex[i]) << 4 | digit(hex[i + 1])));
    }
  } else {
    r.fail("a micromap needs \"triangles\" or \"triangleArray\" and \"data\"");
  }
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> histogram;
  for (const auto& t : records) ++histogram[{t.subdivisionLevel, t.format}];
  std::vector<MicromapUsageKHR> usage;
  for (const auto& [k, n] : histogram) usage.push_back({n, k.first, k.second});
  auto m = Micromap::build({usage, records.data(), sizeof(MicromapTriangleKHR), data, lossy});
  if (!m) r.fail(m.message());
  return std::move(*m);
}

SceneGeometry readGeometry(const Reader& r) {
  SceneGeometry g;
  const std::string type = r.at("type").string();
  if (type != "triangles" && type != "aabbs")
    r.at("type").fail("expected \"triangles\" or \"aabbs\"");
  g.aabbs = type == "aabbs";
  g.opaque = r.has("opaque") && r.at("opaque").boolean();
  if (g.aabbs) {
    const Reader boxes = r.at("aabbs");
    for (size_t i = 0; i < boxes.size(); ++i) g.boxes.push_back(boxes.at(i).floats<6>());
  } else {
    const Reader vertices = r.at("vertices");
    for (size_t i = 0; i < vertices.size(); ++i) g.vertices.push_back(vertices.at(i).floats<3>());
    if (r.has("indices")) {
      const Reader indices = r.at("indices");
      for (size_t i = 0; i < indices.size(); ++i)
        g.indices.push_back(uint32_t(indices.at(i).integer(0, UINT32_MAX)));
    }
  }
  if (r.has("opacityMicromap")) {
    const Reader m = r.at("opacityMicromap");
    SceneMicromapBinding b;
    b.micromap = m.has("micromap") ? int32_t(m.at("micromap").integer(0, INT32_MAX)) : -1;
    const std::string it = m.has("indexType") ? m.at("indexType").string() : "NONE";
    static const std::map<std::string, uint32_t> types = {{"UINT8", kIndexTypeUint8},
                                                          {"UINT16", kIndexTypeUint16},
                                                          {"UINT32", kIndexTypeUint32},
                                                          {"NONE", kIndexTypeNone}};
    auto found = types.find(it);
    if (found == types.end()) m.at("indexType").fail("expected UINT8, UINT16, UINT32 or NONE");
    b.indexType = found->second;
    if (m.has("indices")) {
      const Reader indices = m.at("indices");
      for (size_t i = 0; i < indices.size(); ++i)
        b.indices.push_back(indices.at(i).integer(-4, UINT32_MAX));
    }
    b.baseTriangle =
        m.has("baseTriangle") ? uint32_t(m.at("baseTriangle").integer(0, UINT32_MAX)) : 0;
    g.opacityMicromap = b;
  }
  return g;
}

}  // namespace

Result<Scene> parseSceneJson(const std::string& text) {
  json j;
  try {
    j = json::parse(text, nullptr, true, /*ignore_comments=*/true);
  } catch (const json::parse_error& e) {
    return Status::error(std::string("scene: invalid JSON: ") + e.what());
  }
  try {
    const Reader root(j, "");
    Scene s;
    if (root.has("mode")) {
      const std::string mode = root.at("mode").string();
      if (mode != "ext" && mode != "khr") root.at("mode").fail("expected \"ext\" or \"khr\"");
      s.khr = mode == "khr";
    }
    if (root.has("enableOpacityMicromap"))
      s.enableOpacityMicromap = root.at("enableOpacityMicromap").boolean();
    if (root.has("micromaps")) {
      const Reader ms = root.at("micromaps");
      for (size_t i = 0; i < ms.size(); ++i) s.micromaps.push_back(readMicromap(ms.at(i)));
    }
    const Reader blases = root.at("blases");
    for (size_t i = 0; i < blases.size(); ++i) {
      const Reader b = blases.at(i);
      SceneBlas blas;
      if (b.has("flags")) blas.buildFlags = b.at("flags").flags(kBuildFlags);
      if (b.has("partitionOpaqueTriangles"))
        blas.partitionOpaqueTriangles = b.at("partitionOpaqueTriangles").boolean();
      const Reader gs = b.at("geometries");
      for (size_t k = 0; k < gs.size(); ++k) blas.geometries.push_back(readGeometry(gs.at(k)));
      s.blases.push_back(std::move(blas));
    }
    const Reader instances = root.at("instances");
    for (size_t i = 0; i < instances.size(); ++i) {
      const Reader r = instances.at(i);
      SceneInstance inst;
      inst.blas = uint32_t(r.at("blas").integer(0, UINT32_MAX));
      if (r.has("transform")) {
        const Reader t = r.at("transform");
        if (t.size() != 3) t.fail("expected 3 rows of 4 numbers");
        for (size_t row = 0; row < 3; ++row) inst.transform[row] = t.at(row).floats<4>();
      }
      if (r.has("mask")) inst.mask = uint32_t(r.at("mask").integer(0, 255));
      if (r.has("customIndex"))
        inst.customIndex = uint32_t(r.at("customIndex").integer(0, 0xFFFFFF));
      if (r.has("flags")) inst.flags = r.at("flags").flags(kInstanceFlags);
      s.instances.push_back(inst);
    }
    const Reader rays = root.at("rays");
    for (size_t i = 0; i < rays.size(); ++i) {
      const Reader r = rays.at(i);
      SceneRay ray;
      ray.origin = r.at("origin").floats<3>();
      ray.direction = r.at("direction").floats<3>();
      if (r.has("tMin")) ray.tMin = float(r.at("tMin").number());
      if (r.has("tMax")) ray.tMax = float(r.at("tMax").number());
      if (r.has("cullMask")) ray.cullMask = uint32_t(r.at("cullMask").integer(0, 255));
      if (r.has("flags")) ray.flags = r.at("flags").flags(kRayFlags);
      if (r.has("candidatePolicy")) {
        const std::string p = r.at("candidatePolicy").string();
        if (p != "ignore" && p != "confirm")
          r.at("candidatePolicy").fail("expected \"ignore\" or \"confirm\"");
        ray.confirm = p == "confirm";
      }
      if (!rayOpacityFlagsAreExclusive(ray.flags))
        r.at("flags").fail(
            "OPAQUE, NO_OPAQUE, CULL_OPAQUE and CULL_NO_OPAQUE are mutually exclusive");
      if (!(ray.tMin >= 0 && ray.tMin <= ray.tMax)) r.fail("needs 0 <= tMin <= tMax");
      s.rays.push_back(ray);
    }
    if (Status st = validateScene(s); !st) return st;
    return s;
  } catch (const JsonError& e) {
    return Status::error(e.message);
  } catch (const json::exception& e) {
    return Status::error(std::string("scene: ") + e.what());
  }
}

std::string traceResultsJson(const std::vector<RayTrace>& traces) {
  json rays = json::array();
  static const char* kTypes[] = {"none", "triangle", "aabb"};
  for (const RayTrace& t : traces) {
    json candidates = json::array();
    for (const TraceCandidate& c : t.candidates)
      candidates.push_back({{"type", kTypes[c.type <= 2 ? c.type : 0]},
                            {"instance", c.instance},
                            {"geometry", c.geometry},
                            {"primitive", c.primitive},
                            {"t", c.t}});
    json committed = {{"type", kTypes[t.committed.type <= 2 ? t.committed.type : 0]}};
    if (t.committed.type) {
      committed["instance"] = t.committed.instance;
      committed["geometry"] = t.committed.geometry;
      committed["primitive"] = t.committed.primitive;
      committed["t"] = t.committed.t;
      committed["barycentrics"] = {t.committed.u, t.committed.v};
    }
    rays.push_back({{"candidates", candidates}, {"committed", committed}});
  }
  return json({{"rays", rays}}).dump(1) + "\n";
}

}  // namespace ommx
