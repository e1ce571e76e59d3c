// What to bake for one glTF primitive: UVs, indices and the alpha test of its
// material. Works on any tinygltf::Model, including one built in memory, so
// every index it follows is checked here again, not only by the loader.
#include "tinygltf_includes.h"

#include <cmath>
#include <cstring>

#include "ommx/assets/gltf_micromap.h"

namespace ommx {
namespace {

struct BakeInputError {
  std::string message;
};
[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw BakeInputError{path + ": " + what};
}

std::string item(const char* list, int64_t i) {
  return std::string(list) + "[" + std::to_string(i) + "]";
}

template <class T>
const T& element(const std::vector<T>& v, int64_t i, const std::string& path, const char* list) {
  if (i < 0 || uint64_t(i) >= v.size())
    fail(path,
         std::to_string(i) + " does not exist (" + std::to_string(v.size()) + " " + list + ")");
  return v[size_t(i)];
}

// An accessor's elements: where they start and how far apart they are, after
// checking the chain accessor -> bufferView -> buffer; nullptr data means
// zeros (an accessor without a bufferView).
struct Elements {
  const uint8_t* data = nullptr;
  size_t stride = 0, count = 0;
  int componentType = 0, components = 0;
};

Elements elements(const tinygltf::Model& m, int index, const std::string& path) {
  const tinygltf::Accessor& a = element(m.accessors, index, path, "accessors");
  const std::string at = item("accessors", index);
  if (a.sparse.isSparse) fail(at, "sparse accessors are not supported here");
  const int component = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
  const int components = tinygltf::GetNumComponentsInType(uint32_t(a.type));
  if (component <= 0)
    fail(at + ".componentType", std::to_string(a.componentType) + " is not valid");
  if (components <= 0) fail(at + ".type", "not a valid accessor type");
  Elements e;
  e.count = a.count, e.componentType = a.componentType, e.components = components;
  const size_t size = size_t(component) * size_t(components);
  // Without a bufferView the elements are zeros that take no bytes of the
  // file, so their count alone would decide how much this reader allocates.
  constexpr size_t kMaxZeroElements = size_t(1) << 24;
  if (a.bufferView < 0) {
    if (a.count > kMaxZeroElements)
      fail(at + ".count", std::to_string(a.count) +
                              " elements without a bufferView (all zeros): more than the " +
                              std::to_string(kMaxZeroElements) + " read from no data");
    return e.stride = size, e;
  }
  const tinygltf::BufferView& v =
      element(m.bufferViews, a.bufferView, at + ".bufferView", "bufferViews");
  const std::string vat = item("bufferViews", a.bufferView);
  const tinygltf::Buffer& b = element(m.buffers, v.buffer, vat + ".buffer", "buffers");
  if (!rangeFits(v.byteOffset, 1, 0, v.byteLength, b.data.size()))
    fail(vat, "[" + std::to_string(v.byteOffset) + ", +" + std::to_string(v.byteLength) +
                  ") lies outside the " + std::to_string(b.data.size()) + "-byte buffer");
  e.stride = v.byteStride ? v.byteStride : size;
  if (e.stride < size)
    fail(vat + ".byteStride", std::to_string(v.byteStride) + " is less than the " +
                                  std::to_string(size) + "-byte element");
  if (!rangeFits(a.byteOffset, a.count, e.stride, size, v.byteLength))
    fail(at, std::to_string(a.count) + " elements from byteOffset " + std::to_string(a.byteOffset) +
                 " run past the end of " + vat);
  e.data = b.data.data() + v.byteOffset + a.byteOffset;
  return e;
}

std::vector<float> readUvs(const tinygltf::Model& m, int index, const std::string& path) {
  const Elements e = elements(m, index, path);
  const std::string at = item("accessors", index);
  if (e.components != 2) fail(at + ".type", "a TEXCOORD accessor must be VEC2");
  std::vector<float> out(e.count * 2, 0.0f);
  if (!e.data) return out;
  for (size_t i = 0; i < e.count; ++i)
    for (int c = 0; c < 2; ++c) {
      const uint8_t* p = e.data + i * e.stride;
      float f;
      switch (e.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
          std::memcpy(&f, p + 4 * c, 4);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          f = p[c] / 255.0f;
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t s;
          std::memcpy(&s, p + 2 * c, 2);
          f = s / 65535.0f;
          break;
        }
        default:
          fail(at + ".componentType",
               std::to_string(e.componentType) + " is not FLOAT, UNSIGNED_BYTE or UNSIGNED_SHORT");
      }
      out[2 * i + size_t(c)] = f;
    }
  return out;
}

std::vector<uint32_t> readIndices(const tinygltf::Model& m, int index, const std::string& path) {
  const Elements e = elements(m, index, path);
  const std::string at = item("accessors", index);
  if (e.components != 1) fail(at + ".type", "an index accessor must be SCALAR");
  int size = 0;
  switch (e.componentType) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      size = 1;
      break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
      size = 2;
      break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
      size = 4;
      break;
    default:
      fail(at + ".componentType", std::to_string(e.componentType) +
                                      " is not UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT");
  }
  std::vector<uint32_t> out(e.count, 0);
  if (!e.data) return out;
  for (size_t i = 0; i < e.count; ++i) std::memcpy(&out[i], e.data + i * e.stride, size_t(size));
  return out;
}

TextureAddress addressOf(int wrap, const std::string& path) {
  switch (wrap) {
    case TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE:
      return TextureAddress::kClampToEdge;
    case TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT:
      return TextureAddress::kMirroredRepeat;
    case TINYGLTF_TEXTURE_WRAP_REPEAT:
      return TextureAddress::kRepeat;
    default:
      fail(path, std::to_string(wrap) + " is not 33071, 33648 or 10497");
  }
}

// Alpha of the base colour image times the factor's alpha.
AlphaImage alphaOf(const tinygltf::Image& img, int index, float factor) {
  const std::string at = item("images", index);
  if (img.image.empty() || img.width <= 0 || img.height <= 0)
    fail(at, "the image is not loaded (missing file or undecodable data)");
  if (img.bits != 8 && img.bits != 16) fail(at, std::to_string(img.bits) + " bits per channel");
  if (img.component < 1 || img.component > 4) fail(at, std::to_string(img.component) + " channels");
  const size_t bytes = img.bits / 8;
  const size_t texels = size_t(img.width) * size_t(img.height);
  if (img.image.size() != texels * size_t(img.component) * bytes)
    fail(at, std::to_string(img.image.size()) + " bytes of pixels for " +
                 std::to_string(img.width) + "x" + std::to_string(img.height) + "x" +
                 std::to_string(img.component) + " channels");
  AlphaImage alpha;
  alpha.width = uint32_t(img.width), alpha.height = uint32_t(img.height);
  alpha.alpha.resize(texels);
  // Alpha is the 4th channel, or the 2nd of grey + alpha; otherwise opaque.
  const int channel = img.component == 4 ? 3 : img.component == 2 ? 1 : -1;
  for (size_t t = 0; t < texels; ++t) {
    float a = 1.0f;
    if (channel >= 0) {
      const uint8_t* px = &img.image[(t * size_t(img.component) + size_t(channel)) * bytes];
      a = bytes == 2 ? uint16_t(px[0] | px[1] << 8) / 65535.0f : px[0] / 255.0f;
    }
    alpha.alpha[t] = a * factor;
  }
  return alpha;
}

}  // namespace

Result<GltfBakeInput> readGltfBakeInput(const tinygltf::Model& m, size_t mesh, size_t primitive) {
  const std::string where =
      "meshes[" + std::to_string(mesh) + "].primitives[" + std::to_string(primitive) + "]";
  GltfBakeInput in;
  try {
    if (mesh >= m.meshes.size() || primitive >= m.meshes[mesh].primitives.size())
      fail(where, "does not exist");
    const tinygltf::Primitive& p = m.meshes[mesh].primitives[primitive];
    if (p.material < 0) return in;  // the default material is opaque
    const tinygltf::Material& mat =
        element(m.materials, p.material, where + ".material", "materials");
    if (mat.alphaMode != "MASK") return in;
    if (p.extensions.count(kGltfExtension)) return in;  // already has a micromap
    if (p.mode != TINYGLTF_MODE_TRIANGLES)
      fail(where + ".mode",
           std::to_string(p.mode) + ": only TRIANGLES (4) primitives can be baked");
    const std::string matAt = item("materials", p.material);
    const auto& pbr = mat.pbrMetallicRoughness;
    float factor = 1.0f;
    if (!pbr.baseColorFactor.empty()) {
      if (pbr.baseColorFactor.size() != 4)
        fail(matAt + ".pbrMetallicRoughness.baseColorFactor", "expected 4 numbers");
      factor = float(pbr.baseColorFactor[3]);
      if (!(factor >= 0 && factor <= 1))
        fail(matAt + ".pbrMetallicRoughness.baseColorFactor[3]", "must lie in 0..1");
    }
    if (!(mat.alphaCutoff >= 0 && std::isfinite(mat.alphaCutoff)))
      fail(matAt + ".alphaCutoff", "must be a finite number >= 0");
    in.test.cutoff = float(mat.alphaCutoff);
    in.test.compare = AlphaCompare::kGreaterEqual;  // glTF: opaque where alpha >= alphaCutoff
    int texCoord = 0;
    if (pbr.baseColorTexture.index >= 0) {
      const std::string texAt = matAt + ".pbrMetallicRoughness.baseColorTexture";
      const tinygltf::Texture& tex =
          element(m.textures, pbr.baseColorTexture.index, texAt + ".index", "textures");
      const std::string t = item("textures", pbr.baseColorTexture.index);
      if (tex.source < 0) fail(t, "the base colour texture has no \"source\" image");
      in.alpha =
          alphaOf(element(m.images, tex.source, t + ".source", "images"), tex.source, factor);
      // glTF: a texture without a sampler repeats and filters as the
      // implementation likes; linear is what renderers do, and what the
      // bake assumes whenever no filter is given.
      in.test.addressU = in.test.addressV = TextureAddress::kRepeat;
      in.test.filter = TextureFilter::kBilinear;
      if (tex.sampler >= 0) {
        const tinygltf::Sampler& s = element(m.samplers, tex.sampler, t + ".sampler", "samplers");
        const std::string sAt = item("samplers", tex.sampler);
        if (s.magFilter == TINYGLTF_TEXTURE_FILTER_NEAREST)
          in.test.filter = TextureFilter::kNearest;
        in.test.addressU = addressOf(s.wrapS, sAt + ".wrapS");
        in.test.addressV = addressOf(s.wrapT, sAt + ".wrapT");
      }
      texCoord = pbr.baseColorTexture.texCoord;
      if (texCoord < 0) fail(texAt + ".texCoord", std::to_string(texCoord) + " is negative");
    } else {
      in.alpha.width = in.alpha.height = 1;
      in.alpha.alpha = {factor};
    }
    const std::string uvName = "TEXCOORD_" + std::to_string(texCoord);
    auto uv = p.attributes.find(uvName);
    if (uv == p.attributes.end()) fail(where + ".attributes", "no " + uvName);
    in.uvs = readUvs(m, uv->second, where + ".attributes." + uvName);
    for (const auto& [name, accessor] : p.attributes)
      if (element(m.accessors, accessor, where + ".attributes." + name, "accessors").count !=
          in.uvs.size() / 2)
        fail(where + ".attributes", name + " and " + uvName + " differ in count");
    if (p.indices >= 0) in.indices = readIndices(m, p.indices, where + ".indices");
    in.vertexColors = p.attributes.count("COLOR_0") != 0;
    in.bake = true;
  } catch (const BakeInputError& e) {
    return Status::error(e.message);
  }
  return in;
}

}  // namespace ommx
