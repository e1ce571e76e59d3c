#define TINYGLTF_IMPLEMENTATION
#include "tinygltf_includes.h"

#include "ommx/assets/gltf_micromap.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

namespace ommx {
namespace {

using tinygltf::Value;

// Reading failures carry the JSON path of the problem.
struct GltfError {
  std::string message;
};
[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw GltfError{path + ": " + what};
}

int64_t integer(const Value& v, const std::string& path, int64_t lo, int64_t hi) {
  if (!v.IsNumber()) fail(path, "expected an integer");
  const double d = v.GetNumberAsDouble();
  if (d != std::floor(d) || d < double(lo) || d > double(hi))
    fail(path, "expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi));
  return int64_t(d);
}

std::vector<int64_t> integers(const Value& v, const std::string& path, int64_t lo, int64_t hi) {
  if (!v.IsArray()) fail(path, "expected an array");
  std::vector<int64_t> out;
  for (size_t i = 0; i < v.ArrayLen(); ++i)
    out.push_back(integer(v.Get(int(i)), path + "[" + std::to_string(i) + "]", lo, hi));
  return out;
}

// The bytes of a buffer view, checked against its buffer.
std::span<const uint8_t> viewBytes(const tinygltf::Model& m, int64_t view,
                                   const std::string& path) {
  if (view < 0 || view >= int64_t(m.bufferViews.size()))
    fail(path, "bufferView " + std::to_string(view) + " does not exist (" +
                   std::to_string(m.bufferViews.size()) + " buffer views)");
  const tinygltf::BufferView& bv = m.bufferViews[size_t(view)];
  if (bv.buffer < 0 || bv.buffer >= int(m.buffers.size()))
    fail(path, "its buffer " + std::to_string(bv.buffer) + " does not exist");
  const auto& data = m.buffers[size_t(bv.buffer)].data;
  if (!rangeFits(bv.byteOffset, 1, 0, bv.byteLength, data.size()))
    fail(path, "bufferView " + std::to_string(view) + " [" + std::to_string(bv.byteOffset) + ", " +
                   std::to_string(bv.byteOffset + bv.byteLength) + ") lies outside its " +
                   std::to_string(data.size()) + "-byte buffer");
  return std::span(data).subspan(bv.byteOffset, bv.byteLength);
}

// The micromap index of every triangle, from a SCALAR integer accessor.
void readIndices(const tinygltf::Model& m, int64_t accessor, uint32_t triangles,
                 const std::string& path, GltfMicromapBinding& out) {
  if (accessor < 0 || accessor >= int64_t(m.accessors.size()))
    fail(path, "accessor " + std::to_string(accessor) + " does not exist");
  const tinygltf::Accessor& a = m.accessors[size_t(accessor)];
  if (a.type != TINYGLTF_TYPE_SCALAR) fail(path, "the accessor must be SCALAR");
  int size = 0;
  bool isSigned = false;
  switch (a.componentType) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
      size = 1, isSigned = true;
      break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      size = 1;
      break;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
      size = 2, isSigned = true;
      break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
      size = 2;
      break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
      size = 4;
      break;
    default:
      fail(path, "componentType " + std::to_string(a.componentType) +
                     " is not an 8-, 16- or 32-bit integer");
  }
  if (a.count != triangles)
    fail(path, std::to_string(a.count) + " indices for a primitive of " +
                   std::to_string(triangles) + " triangles");
  if (a.bufferView < 0) fail(path, "the accessor has no bufferView");
  const auto bytes = viewBytes(m, a.bufferView, path);
  const size_t stride = m.bufferViews[size_t(a.bufferView)].byteStride
                            ? m.bufferViews[size_t(a.bufferView)].byteStride
                            : size_t(size);
  if (!rangeFits(a.byteOffset, a.count, stride, size_t(size), bytes.size()))
    fail(path, "the accessor's data runs past its bufferView");
  out.indexType = size == 1 ? kIndexTypeUint8 : size == 2 ? kIndexTypeUint16 : kIndexTypeUint32;
  out.rawIndices.resize(a.count * size_t(size));
  for (size_t i = 0; i < a.count; ++i) {
    const uint8_t* p = bytes.data() + a.byteOffset + i * stride;
    uint32_t raw = 0;
    std::memcpy(&raw, p, size_t(size));
    int64_t value = raw;
    if (isSigned) value = size == 1 ? int64_t(int8_t(raw)) : int64_t(int16_t(raw));
    const uint32_t all = size == 4 ? 0xFFFFFFFFu : (1u << (8 * size)) - 1u;
    if (isSigned && value < -4)
      fail(path + "[" + std::to_string(i) + "]",
           std::to_string(value) + " is negative but not a special index -1..-4");
    if (!isSigned && all - raw <= 3)
      value = -1 - int64_t(all - raw);  // the unsigned cast of -1..-4
    out.indices.push_back(value);
    const uint32_t asUnsigned = uint32_t(uint64_t(value)) & all;
    std::memcpy(out.rawIndices.data() + i * size_t(size), &asUnsigned, size_t(size));
  }
}

uint32_t triangleCount(const tinygltf::Model& m, const tinygltf::Primitive& p) {
  if (p.mode != TINYGLTF_MODE_TRIANGLES) return 0;
  if (p.indices >= 0 && p.indices < int(m.accessors.size()))
    return uint32_t(m.accessors[size_t(p.indices)].count / 3);
  auto pos = p.attributes.find("POSITION");
  if (pos == p.attributes.end() || pos->second < 0 || pos->second >= int(m.accessors.size()))
    return 0;
  return uint32_t(m.accessors[size_t(pos->second)].count / 3);
}

int appendToBuffer(tinygltf::Model& m, std::span<const uint8_t> bytes) {
  if (m.buffers.empty()) m.buffers.emplace_back();
  tinygltf::Buffer& b = m.buffers.back();
  while (b.data.size() % 4) b.data.push_back(0);
  tinygltf::BufferView view;
  view.buffer = int(m.buffers.size() - 1);
  view.byteOffset = b.data.size();
  view.byteLength = bytes.size();
  b.data.insert(b.data.end(), bytes.begin(), bytes.end());
  m.bufferViews.push_back(view);
  return int(m.bufferViews.size() - 1);
}

}  // namespace

TrianglesOpacityMicromap GltfMicromapBinding::binding(
    const std::vector<Micromap>& micromaps) const {
  return {indexType, rawIndices.data(), indexTypeSize(indexType), baseTriangle,
          micromap >= 0 ? &micromaps[size_t(micromap)] : nullptr};
}

Result<tinygltf::Model> loadGltf(const std::string& path) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  const bool glb = std::filesystem::path(path).extension() == ".glb";
  const bool ok = glb ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                      : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  if (!ok) return Status::error(path + ": " + (err.empty() ? "cannot load the glTF asset" : err));
  return model;
}

Status saveGltf(const tinygltf::Model& model, const std::string& path) {
  tinygltf::TinyGLTF writer;
  const bool glb = std::filesystem::path(path).extension() == ".glb";
  tinygltf::Model copy = model;
  if (!glb) {
    // External buffers go beside the output, named after it.
    const auto stem = std::filesystem::path(path).stem().string();
    for (size_t i = 0; i < copy.buffers.size(); ++i)
      if (copy.buffers[i].uri.rfind("data:", 0) != 0)
        copy.buffers[i].uri =
            stem + (copy.buffers.size() > 1 ? "_" + std::to_string(i) : "") + ".bin";
  }
  if (!writer.WriteGltfSceneToFile(&copy, path, /*embedImages=*/glb, /*embedBuffers=*/glb,
                                   /*prettyPrint=*/true,
                                   /*writeBinary=*/glb))
    return Status::error(path + ": cannot write the glTF asset");
  return {};
}

Result<GltfMicromaps> readGltfMicromaps(const tinygltf::Model& m) {
  GltfMicromaps out;
  try {
    auto root = m.extensions.find(kGltfExtension);
    if (root != m.extensions.end()) {
      const std::string base = std::string("extensions.") + kGltfExtension;
      const Value& ext = root->second;
      if (!ext.IsObject() || !ext.Has("micromaps"))
        fail(base, "expected an object with \"micromaps\"");
      const Value& maps = ext.Get("micromaps");
      if (!maps.IsArray()) fail(base + ".micromaps", "expected an array");
      for (size_t i = 0; i < maps.ArrayLen(); ++i) {
        const std::string at = base + ".micromaps[" + std::to_string(i) + "]";
        const Value& mm = maps.Get(int(i));
        for (const char* key : {"data", "triangles", "usageCounts", "usageLevels", "usageFormats"})
          if (!mm.Has(key)) fail(at, std::string("missing \"") + key + "\"");
        const auto counts = integers(mm.Get("usageCounts"), at + ".usageCounts", 0, UINT32_MAX);
        const auto levels = integers(mm.Get("usageLevels"), at + ".usageLevels", 0, UINT32_MAX);
        const auto formats = integers(mm.Get("usageFormats"), at + ".usageFormats", 0, UINT32_MAX);
        if (counts.size() != levels.size() || counts.size() != formats.size())
          fail(at, "usageCounts, usageLevels and usageFormats differ in length (" +
                       std::to_string(counts.size()) + ", " + std::to_string(levels.size()) + ", " +
                       std::to_string(formats.size()) + ")");
        std::vector<MicromapUsageKHR> usage;
        uint64_t total = 0;
        for (size_t k = 0; k < counts.size(); ++k) {
          usage.push_back({uint32_t(counts[k]), uint32_t(levels[k]), uint32_t(formats[k])});
          total += uint64_t(counts[k]);
        }
        const auto records = viewBytes(
            m, integer(mm.Get("triangles"), at + ".triangles", 0, INT32_MAX), at + ".triangles");
        if (records.size() != total * sizeof(MicromapTriangleKHR))
          fail(at + ".triangles", std::to_string(records.size()) +
                                      " bytes, but the usage counts describe " +
                                      std::to_string(total) + " 8-byte triangle records");
        const auto data =
            viewBytes(m, integer(mm.Get("data"), at + ".data", 0, INT32_MAX), at + ".data");
        auto built =
            Micromap::build({usage, records.data(), sizeof(MicromapTriangleKHR), data, false});
        if (!built) fail(at, built.message());
        out.micromaps.push_back(std::move(*built));
      }
    }
    for (size_t mi = 0; mi < m.meshes.size(); ++mi)
      for (size_t pi = 0; pi < m.meshes[mi].primitives.size(); ++pi) {
        const tinygltf::Primitive& p = m.meshes[mi].primitives[pi];
        auto e = p.extensions.find(kGltfExtension);
        if (e == p.extensions.end()) continue;
        const std::string at = "meshes[" + std::to_string(mi) + "].primitives[" +
                               std::to_string(pi) + "].extensions." + kGltfExtension;
        const Value& v = e->second;
        if (!v.IsObject()) fail(at, "expected an object");
        GltfMicromapBinding b;
        b.mesh = int(mi), b.primitive = int(pi);
        if (!v.Has("micromapIndices")) fail(at, "missing \"micromapIndices\"");
        if (v.Has("micromap")) {
          b.micromap = int(integer(v.Get("micromap"), at + ".micromap", 0, INT32_MAX));
          if (b.micromap >= int(out.micromaps.size()))
            fail(at + ".micromap", std::to_string(b.micromap) + " does not exist (" +
                                       std::to_string(out.micromaps.size()) + " micromaps)");
        }
        if (v.Has("micromapBaseTriangle"))
          b.baseTriangle = uint32_t(
              integer(v.Get("micromapBaseTriangle"), at + ".micromapBaseTriangle", 0, UINT32_MAX));
        const uint32_t triangles = triangleCount(m, p);
        if (triangles == 0) fail(at, "the primitive has no triangles (mode must be TRIANGLES)");
        readIndices(m, integer(v.Get("micromapIndices"), at + ".micromapIndices", 0, INT32_MAX),
                    triangles, at + ".micromapIndices", b);
        const uint32_t available =
            b.micromap >= 0 ? out.micromaps[size_t(b.micromap)].triangleCount() : 0;
        for (size_t t = 0; t < b.indices.size(); ++t) {
          if (b.indices[t] < 0) continue;
          if (b.micromap < 0)
            fail(at + ".micromapIndices[" + std::to_string(t) + "]",
                 "no micromap, so only special indices may appear");
          if (uint64_t(b.indices[t]) + b.baseTriangle >= available)
            fail(at + ".micromapIndices[" + std::to_string(t) + "]",
                 std::to_string(b.indices[t]) + " + micromapBaseTriangle " +
                     std::to_string(b.baseTriangle) + " is past the micromap's " +
                     std::to_string(available) + " triangles");
        }
        out.primitives.push_back(std::move(b));
      }
  } catch (const GltfError& e) {
    return Status::error(e.message);
  }
  return out;
}

Status addGltfMicromap(tinygltf::Model& m, int mesh, int primitive, const BakeResult& bake) {
  if (mesh < 0 || mesh >= int(m.meshes.size()) || primitive < 0 ||
      primitive >= int(m.meshes[size_t(mesh)].primitives.size()))
    return Status::error("meshes[" + std::to_string(mesh) + "].primitives[" +
                         std::to_string(primitive) + "] does not exist");
  // The micromap: records and data as the Vulkan build input.
  std::vector<uint8_t> records(bake.triangles.size() * sizeof(MicromapTriangleKHR));
  if (!records.empty()) std::memcpy(records.data(), bake.triangles.data(), records.size());
  const int recordsView = appendToBuffer(m, records);
  const int dataView = appendToBuffer(m, bake.data);
  Value::Array counts, levels, formats;
  for (const auto& u : bake.usage) {
    counts.push_back(Value(int(u.count)));
    levels.push_back(Value(int(u.subdivisionLevel)));
    formats.push_back(Value(int(u.format)));
  }
  Value::Object micromap{{"data", Value(dataView)},
                         {"triangles", Value(recordsView)},
                         {"usageCounts", Value(counts)},
                         {"usageLevels", Value(levels)},
                         {"usageFormats", Value(formats)}};
  Value::Object root;
  Value::Array maps;
  if (auto it = m.extensions.find(kGltfExtension);
      it != m.extensions.end() && it->second.Has("micromaps")) {
    root = it->second.Get<Value::Object>();
    maps = it->second.Get("micromaps").Get<Value::Array>();
  }
  const int micromapIndex = int(maps.size());
  maps.push_back(Value(micromap));
  root["micromaps"] = Value(maps);
  m.extensions[kGltfExtension] = Value(root);

  // The indices: signed, so special indices read as -1..-4; the narrowest
  // glTF type that holds them (BYTE, SHORT, else UNSIGNED_INT with the
  // unsigned cast, as glTF has no 32-bit signed type).
  int64_t maxIndex = -1;
  for (int64_t v : bake.signedIndices) maxIndex = std::max(maxIndex, v);
  tinygltf::Accessor accessor;
  std::vector<uint8_t> bytes;
  if (maxIndex <= 127) {
    accessor.componentType = TINYGLTF_COMPONENT_TYPE_BYTE;
    for (int64_t v : bake.signedIndices) bytes.push_back(uint8_t(int8_t(v)));
  } else if (maxIndex <= 32767) {
    accessor.componentType = TINYGLTF_COMPONENT_TYPE_SHORT;
    for (int64_t v : bake.signedIndices) {
      const int16_t s = int16_t(v);
      bytes.insert(bytes.end(), reinterpret_cast<const uint8_t*>(&s),
                   reinterpret_cast<const uint8_t*>(&s) + 2);
    }
  } else {
    accessor.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    for (int64_t v : bake.signedIndices) {
      const uint32_t u = uint32_t(uint64_t(v));
      bytes.insert(bytes.end(), reinterpret_cast<const uint8_t*>(&u),
                   reinterpret_cast<const uint8_t*>(&u) + 4);
    }
  }
  accessor.bufferView = appendToBuffer(m, bytes);
  accessor.type = TINYGLTF_TYPE_SCALAR;
  accessor.count = bake.signedIndices.size();
  m.accessors.push_back(accessor);
  Value::Object prim{{"micromap", Value(micromapIndex)},
                     {"micromapIndices", Value(int(m.accessors.size() - 1))},
                     {"micromapBaseTriangle", Value(0)}};
  m.meshes[size_t(mesh)].primitives[size_t(primitive)].extensions[kGltfExtension] = Value(prim);
  if (std::find(m.extensionsUsed.begin(), m.extensionsUsed.end(), kGltfExtension) ==
      m.extensionsUsed.end())
    m.extensionsUsed.push_back(kGltfExtension);
  return {};
}

}  // namespace ommx
