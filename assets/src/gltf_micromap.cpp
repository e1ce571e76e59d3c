#define TINYGLTF_IMPLEMENTATION
#include "tinygltf_includes.h"

#include "ommx/assets/gltf_micromap.h"

#include "gltf_validate.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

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

// glTF gives every attribute of a primitive the same count; without indices
// that count makes the triangles (POSITION is not required, so any will do).
uint32_t triangleCount(const tinygltf::Model& m, const tinygltf::Primitive& p) {
  if (p.mode != TINYGLTF_MODE_TRIANGLES) return 0;
  if (p.indices >= 0 && p.indices < int(m.accessors.size()))
    return uint32_t(m.accessors[size_t(p.indices)].count / 3);
  auto attribute = p.attributes.find("POSITION");
  if (attribute == p.attributes.end()) attribute = p.attributes.begin();
  if (attribute == p.attributes.end() || attribute->second < 0 ||
      attribute->second >= int(m.accessors.size()))
    return 0;
  return uint32_t(m.accessors[size_t(attribute->second)].count / 3);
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

namespace {

// One line: tinygltf ends each of its messages with a newline, and input
// strings (keys, URIs) may hold control characters, written as escapes.
std::string oneLine(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '\n') {
      out += "; ";
    } else if (c < 0x20 || c == 0x7F) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    } else {
      out += char(c);
    }
  }
  return out;
}

// tinygltf's decoder, after refusing an image too large to hold in memory
// from its header alone.
bool loadImage(tinygltf::Image* image, const int index, std::string* err, std::string* warn,
               int width, int height, const unsigned char* bytes, int size, void* user) {
  const auto& options = *static_cast<const GltfLoadOptions*>(user);
  int w = 0, h = 0, comp = 0;
  if (!stbi_info_from_memory(bytes, size, &w, &h, &comp)) {
    if (err)
      *err += "images[" + std::to_string(index) +
              "]: not a PNG or JPEG image stb_image can decode (" +
              (stbi_failure_reason() ? stbi_failure_reason() : "unknown") + ")\n";
    return false;
  }
  if (uint64_t(w) * uint64_t(h) > options.maxImageTexels) {
    if (err)
      *err += "images[" + std::to_string(index) + "]: " + std::to_string(w) + "x" +
              std::to_string(h) + " = " + std::to_string(uint64_t(w) * uint64_t(h)) +
              " texels, above the limit of " + std::to_string(options.maxImageTexels) +
              " (GltfLoadOptions::maxImageTexels)\n";
    return false;
  }
  return tinygltf::LoadImageData(image, index, err, warn, width, height, bytes, size, nullptr);
}

bool noFileExists(const std::string&, void*) { return false; }
std::string noExpand(const std::string& path, void*) { return path; }
bool noRead(std::vector<unsigned char>*, std::string* err, const std::string& path, void*) {
  if (err) *err += "'" + path + "': external files are not read (GltfLoadOptions::externalFiles)\n";
  return false;
}
bool noWrite(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err) *err += "writing is not allowed here\n";
  return false;
}

}  // namespace

Result<tinygltf::Model> loadGltfFromMemory(std::span<const uint8_t> bytes, bool binary,
                                           const std::string& baseDir,
                                           const GltfLoadOptions& options) {
  // tinygltf takes the size as unsigned int.
  if (bytes.size() > UINT32_MAX)
    return Status::error(std::to_string(bytes.size()) + " bytes, above the 4 GiB glTF limit");
  std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  gltf_detail::GlbChunks chunks;
  if (binary) {
    auto split = gltf_detail::splitGlb(bytes);
    if (!split) return Status::error(oneLine(split.message()));
    chunks = *split;
    text = chunks.json;
  }
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text.begin(), text.end());
  } catch (const nlohmann::json::exception& e) {
    return Status::error(oneLine(std::string("glTF: invalid JSON: ") + e.what()));
  }
  if (Status s = gltf_detail::validateGltfJson(doc, binary, chunks.bin.size()); !s)
    return Status::error(oneLine(s.message()));

  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(loadImage, const_cast<GltfLoadOptions*>(&options));
  if (!options.externalFiles)
    loader.SetFsCallbacks({noFileExists, noExpand, noRead, noWrite, nullptr});
  tinygltf::Model model;
  std::string err, warn;
  bool ok = false;
  try {
    ok = binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(),
                                              unsigned(bytes.size()), baseDir)
                : loader.LoadASCIIFromString(&model, &err, &warn, text.data(),
                                             unsigned(text.size()), baseDir);
  } catch (const std::exception& e) {  // tinygltf throws on some input (std::out_of_range)
    return Status::error(oneLine(std::string("glTF: ") + e.what()));
  }
  if (!ok) return Status::error(err.empty() ? "cannot load the glTF asset" : oneLine(err));
  return model;
}

Result<tinygltf::Model> loadGltf(const std::string& path, const GltfLoadOptions& options) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return Status::error(path + ": cannot read: " + ec.message());
  if (size > UINT32_MAX)
    return Status::error(path + ": " + std::to_string(size) + " bytes, above the 4 GiB glTF limit");
  std::vector<uint8_t> bytes(size);
  std::ifstream in(path, std::ios::binary);
  if (!in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(size)))
    return Status::error(path + ": cannot read");
  const bool glb = std::filesystem::path(path).extension() == ".glb";
  auto base = std::filesystem::path(path).parent_path().string();
  auto model = loadGltfFromMemory(bytes, glb, base.empty() ? "." : base, options);
  if (!model) return Status::error(path + ": " + model.message());
  return model;
}

namespace {

// tinygltf's image writer serialises an image it cannot encode as
// {"bufferView": -1, "mimeType": ""} (an image never decoded, such as a
// missing file, or a format other than 8-bit PNG/JPEG/BMP), and reads an
// empty pixel vector. This one keeps the reference of an image it did not
// decode, re-encodes the rest as PNG, and records what it cannot write.
struct ImageWriter {
  tinygltf::FsCallbacks fs{&tinygltf::FileExists, &tinygltf::ExpandFilePath,
                           &tinygltf::ReadWholeFile, &tinygltf::WriteWholeFile, nullptr};
  std::string error;
  int index = 0;
};

bool writeImage(const std::string* basepath, const std::string* filename,
                const tinygltf::Image* image, bool embed, std::string* uri, void* user) {
  auto& w = *static_cast<ImageWriter*>(user);
  const std::string at = "image " + std::to_string(w.index++) + " (\"" + *filename + "\")";
  if (image->image.empty()) {  // never decoded: keep the reference it had
    *uri = image->uri;
    if (uri->empty()) w.error = at + ": neither pixels nor a uri to write";
    return true;
  }
  if (!embed && !image->uri.empty() && image->uri.rfind("data:", 0) != 0) {
    // Beside a .gltf: re-encoded under its own name when tinygltf can, else
    // the reference is kept (the file is not copied).
    std::string ext = std::filesystem::path(*filename).extension().string();
    if (image->bits == 8 && (ext == ".png" || ext == ".jpg" || ext == ".bmp") &&
        tinygltf::WriteImageData(basepath, filename, image, embed, uri, &w.fs) && !uri->empty())
      return true;
    *uri = image->uri;
    return true;
  }
  if (image->bits != 8) {
    w.error = at + ": a " + std::to_string(image->bits) +
              "-bit image can only be kept as a file reference, not embedded";
    return false;
  }
  const std::string png = std::filesystem::path(*filename).stem().string() + ".png";
  if (!tinygltf::WriteImageData(basepath, &png, image, embed, uri, &w.fs) || uri->empty()) {
    w.error = at + ": cannot encode it as PNG";
    return false;
  }
  return true;
}

// tinygltf serialises an element whose properties all have their default
// values (a scene without nodes, a node without anything) as null, which is
// not a glTF object; put the empty objects back.
void restoreEmptyObjects(nlohmann::json& doc) {
  if (!doc.is_object()) return;
  for (auto& [key, list] : doc.items())
    if (list.is_array())
      for (auto& e : list) {
        if (e.is_null() && key != "extensionsUsed" && key != "extensionsRequired")
          e = nlohmann::json::object();
      }
}

// The same on a written .glb: the JSON chunk is parsed, repaired and written
// back with its padding; the other chunks are kept as they are.
std::string repairGlb(const std::string& glb) {
  const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(glb.data()), glb.size());
  auto chunks = gltf_detail::splitGlb(bytes);
  if (!chunks) return glb;
  auto doc = nlohmann::json::parse(chunks->json, nullptr, false);
  if (doc.is_discarded()) return glb;
  restoreEmptyObjects(doc);
  std::string text = doc.dump();
  while (text.size() % 4) text.push_back(' ');
  const size_t rest = 20 + chunks->json.size();  // the chunks after the JSON one
  std::string out(12, '\0');
  const uint32_t jsonLength = uint32_t(text.size());
  out.append(reinterpret_cast<const char*>(&jsonLength), 4);
  out.append("JSON", 4);
  out += text;
  out.append(glb, rest, std::string::npos);
  const uint32_t header[3] = {0x46546C67u, 2, uint32_t(out.size())};  // "glTF"
  std::memcpy(out.data(), header, 12);
  return out;
}

Status repairWritten(const std::string& path, bool glb) {
  std::ifstream in(path, std::ios::binary);
  std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  if (!in.good() && !in.eof()) return Status::error(path + ": cannot read back what was written");
  in.close();
  if (glb) {
    text = repairGlb(text);
  } else {
    auto doc = nlohmann::json::parse(text, nullptr, false);
    if (doc.is_discarded()) return Status::error(path + ": tinygltf wrote invalid JSON");
    restoreEmptyObjects(doc);
    text = doc.dump(2) + "\n";
  }
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  return out ? Status() : Status::error(path + ": cannot write the glTF asset");
}

}  // namespace

Status saveGltf(const tinygltf::Model& model, const std::string& path) {
  tinygltf::TinyGLTF writer;
  ImageWriter images;
  writer.SetImageWriter(writeImage, &images);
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
  const bool ok = writer.WriteGltfSceneToFile(&copy, path, /*embedImages=*/glb,
                                              /*embedBuffers=*/glb,
                                              /*prettyPrint=*/true,
                                              /*writeBinary=*/glb);
  if (!images.error.empty()) return Status::error(path + ": " + images.error);
  if (!ok) return Status::error(path + ": cannot write the glTF asset");
  return repairWritten(path, glb);
}

Result<std::string> gltfToGlb(const tinygltf::Model& model) {
  tinygltf::TinyGLTF writer;
  ImageWriter images;
  writer.SetImageWriter(writeImage, &images);
  std::ostringstream out;
  const bool ok = writer.WriteGltfSceneToStream(&model, out, /*prettyPrint=*/false,
                                                /*writeBinary=*/true);
  if (!images.error.empty()) return Status::error(images.error);
  if (!ok) return Status::error("cannot write the glTF asset");
  return repairGlb(out.str());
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
  if (bake.signedIndices.empty())
    return Status::error("addGltfMicromap: the bake has no triangles");
  // A bake whose every triangle is a special index has no micromap: glTF
  // forbids the empty buffer views one would need, so the primitive gets its
  // indices and no "micromap".
  int micromapIndex = -1;
  if (!bake.triangles.empty()) {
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
    micromapIndex = int(maps.size());
    maps.push_back(Value(micromap));
    root["micromaps"] = Value(maps);
    m.extensions[kGltfExtension] = Value(root);
  }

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
  Value::Object prim{{"micromapIndices", Value(int(m.accessors.size() - 1))},
                     {"micromapBaseTriangle", Value(0)}};
  if (micromapIndex >= 0) prim["micromap"] = Value(micromapIndex);
  m.meshes[size_t(mesh)].primitives[size_t(primitive)].extensions[kGltfExtension] = Value(prim);
  if (std::find(m.extensionsUsed.begin(), m.extensionsUsed.end(), kGltfExtension) ==
      m.extensionsUsed.end())
    m.extensionsUsed.push_back(kGltfExtension);
  return {};
}

}  // namespace ommx
