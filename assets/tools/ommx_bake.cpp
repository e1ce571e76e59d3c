// ommx-bake: bakes opacity micromaps for every alpha-masked primitive of a
// glTF asset and writes them with EXT_mesh_opacity_micromap.
#include <unistd.h>

#include "tinygltf_includes.h"

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>

#include "ommx/assets/gltf_micromap.h"

namespace {

const char* kUsage = R"(Usage: ommx-bake <model.gltf|.glb> -o <baked.gltf|.glb> [options]

Bakes an opacity micromap for every primitive whose material has alphaMode MASK (base
colour texture alpha times baseColorFactor alpha, alphaCutoff, the texture's sampler) and
stores it with the glTF extension EXT_mesh_opacity_micromap (listed in extensionsUsed).
Everything else in the asset is kept.

Options:
  --format 2|4            2- or 4-state micromaps (default 4)
  --level N               fixed subdivision level (default 5)
  --auto                  a level per triangle from its texel footprint
  --max-level N           upper bound for --auto (default 10)
  --texels-per-micro F    --auto target: texels per micro-triangle (default 1)
  --budget BYTES          lower levels where it costs least until the state data fits
  --resolve opaque|transparent|majority   2-state: the state of undecided micro-triangles
  --target khr|ext        ext forbids UINT8 micromap indices (default khr)
  --no-special            never use special indices for uniform triangles
  --no-dedupe             store identical triangles separately
  --threads N             worker threads (default: all cores)
  --debug-png PREFIX      write PREFIX<mesh>_<primitive>.png: states over the texture in UV space
  --quiet                 no progress or statistics
  --help
Ctrl-C cancels a bake (nothing is written).
)";

std::atomic<bool> interrupted{false};
void onSigint(int) { interrupted = true; }

int fail(const std::string& m) {
  std::fprintf(stderr, "ommx-bake: %s\n", m.c_str());
  return 1;
}

// The accessor's elements as floats (float or normalized integer VEC2).
bool readUvs(const tinygltf::Model& m, int accessor, std::vector<float>& out, std::string& error) {
  if (accessor < 0 || accessor >= int(m.accessors.size())) return error = "no such accessor", false;
  const auto& a = m.accessors[size_t(accessor)];
  if (a.type != TINYGLTF_TYPE_VEC2 || a.bufferView < 0)
    return error = "TEXCOORD must be a VEC2 accessor with a bufferView", false;
  if (a.bufferView >= int(m.bufferViews.size()))
    return error = "TEXCOORD bufferView does not exist", false;
  const auto& v = m.bufferViews[size_t(a.bufferView)];
  if (v.buffer < 0 || v.buffer >= int(m.buffers.size()))
    return error = "TEXCOORD buffer does not exist", false;
  const auto& data = m.buffers[size_t(v.buffer)].data;
  const int comp = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
  if (comp <= 0) return error = "TEXCOORD has an invalid component type", false;
  const size_t stride = v.byteStride ? v.byteStride : size_t(2 * comp);
  if (!ommx::rangeFits(uint64_t(v.byteOffset) + a.byteOffset, a.count, stride, size_t(2 * comp),
                       data.size()))
    return error = "TEXCOORD data runs past its buffer", false;
  out.resize(a.count * 2);
  for (size_t i = 0; i < a.count; ++i)
    for (int c = 0; c < 2; ++c) {
      const uint8_t* p = data.data() + v.byteOffset + a.byteOffset + i * stride + c * comp;
      float f;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
          std::memcpy(&f, p, 4);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          f = *p / 255.0f;
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t s;
          std::memcpy(&s, p, 2);
          f = s / 65535.0f;
          break;
        }
        default:
          return error = "TEXCOORD component type " + std::to_string(a.componentType) +
                         " is not supported",
                 false;
      }
      out[2 * i + c] = f;
    }
  return true;
}

bool readIndices(const tinygltf::Model& m, int accessor, std::vector<uint32_t>& out,
                 std::string& error) {
  const auto& a = m.accessors[size_t(accessor)];
  if (a.type != TINYGLTF_TYPE_SCALAR || a.bufferView < 0)
    return error = "indices must be a SCALAR accessor", false;
  const auto& v = m.bufferViews[size_t(a.bufferView)];
  const auto& data = m.buffers[size_t(v.buffer)].data;
  const int size = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
  const size_t stride = v.byteStride ? v.byteStride : size_t(size);
  if (size != 1 && size != 2 && size != 4) return error = "unsupported index component type", false;
  if (!ommx::rangeFits(uint64_t(v.byteOffset) + a.byteOffset, a.count, stride, size_t(size),
                       data.size()))
    return error = "index data runs past its buffer", false;
  out.resize(a.count);
  for (size_t i = 0; i < a.count; ++i) {
    uint32_t x = 0;
    std::memcpy(&x, data.data() + v.byteOffset + a.byteOffset + i * stride, size_t(size));
    out[i] = x;
  }
  return true;
}

ommx::TextureAddress addressOf(int wrap) {
  switch (wrap) {
    case TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE:
      return ommx::TextureAddress::kClampToEdge;
    case TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT:
      return ommx::TextureAddress::kMirroredRepeat;
    default:
      return ommx::TextureAddress::kRepeat;
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string input, output, debugPrefix;
  ommx::BakeOptions options;
  bool quiet = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "ommx-bake: %s needs a value\n", a.c_str());
        std::exit(1);
      }
      return argv[++i];
    };
    auto number = [&](double lo, double hi) {
      const std::string v = value();
      char* end = nullptr;
      const double d = std::strtod(v.c_str(), &end);
      if (!end || *end || d < lo || d > hi) {
        std::fprintf(stderr, "ommx-bake: %s: '%s' is not a number in %g..%g\n", a.c_str(),
                     v.c_str(), lo, hi);
        std::exit(1);
      }
      return d;
    };
    if (a == "--help" || a == "-h") return std::fputs(kUsage, stdout), 0;
    if (a == "-o")
      output = value();
    else if (a == "--format") {
      const double f = number(2, 4);
      if (f != 2 && f != 4) return fail("--format: expected 2 or 4");
      options.format = f == 2 ? ommx::kFormat2State : ommx::kFormat4State;
    } else if (a == "--level")
      options.subdivisionLevel = uint32_t(number(0, 12));
    else if (a == "--auto")
      options.automaticLevel = true;
    else if (a == "--max-level")
      options.maxSubdivisionLevel = uint32_t(number(0, 12));
    else if (a == "--texels-per-micro")
      options.texelsPerMicroTriangle = float(number(1e-3, 1e6));
    else if (a == "--budget")
      options.memoryBudget = uint64_t(number(1, 1e15));
    else if (a == "--threads")
      options.threads = uint32_t(number(1, 1024));
    else if (a == "--no-special")
      options.specialIndices = false;
    else if (a == "--no-dedupe")
      options.deduplicate = false;
    else if (a == "--debug-png")
      debugPrefix = value();
    else if (a == "--quiet")
      quiet = true;
    else if (a == "--resolve") {
      const std::string r = value();
      if (r == "opaque")
        options.resolve2State = ommx::UnknownResolution::kOpaque;
      else if (r == "transparent")
        options.resolve2State = ommx::UnknownResolution::kTransparent;
      else if (r == "majority")
        options.resolve2State = ommx::UnknownResolution::kMajority;
      else
        return fail("--resolve: expected opaque, transparent or majority");
    } else if (a == "--target") {
      const std::string t = value();
      if (t != "khr" && t != "ext") return fail("--target: expected khr or ext");
      options.allowUint8Indices = t == "khr";
    } else if (!a.empty() && a[0] == '-') {
      return fail("unknown option '" + a + "' (see --help)");
    } else if (input.empty()) {
      input = a;
    } else {
      return fail("more than one input");
    }
  }
  if (input.empty() || output.empty())
    return fail("usage: ommx-bake <model.gltf> -o <baked.gltf> (see --help)");
  auto model = ommx::loadGltf(input);
  if (!model) return fail(model.message());
  auto existing = ommx::readGltfMicromaps(*model);
  if (!existing) return fail(input + ": " + existing.message());

  std::signal(SIGINT, onSigint);
  const bool tty = !quiet && isatty(2);
  int baked = 0;
  for (size_t mi = 0; mi < model->meshes.size(); ++mi)
    for (size_t pi = 0; pi < model->meshes[mi].primitives.size(); ++pi) {
      const tinygltf::Primitive& p = model->meshes[mi].primitives[pi];
      const std::string where =
          "meshes[" + std::to_string(mi) + "].primitives[" + std::to_string(pi) + "]";
      if (p.material < 0 || p.material >= int(model->materials.size())) continue;
      const tinygltf::Material& mat = model->materials[size_t(p.material)];
      if (mat.alphaMode != "MASK") continue;
      if (p.mode != TINYGLTF_MODE_TRIANGLES)
        return fail(where + ": only TRIANGLES primitives can be baked");
      if (p.extensions.count(ommx::kGltfExtension)) continue;  // already has a micromap
      const auto& pbr = mat.pbrMetallicRoughness;
      const float factor = pbr.baseColorFactor.size() == 4 ? float(pbr.baseColorFactor[3]) : 1.0f;
      ommx::AlphaImage alpha;
      ommx::AlphaTest test;
      test.cutoff = float(mat.alphaCutoff);
      test.compare = ommx::AlphaCompare::kGreaterEqual;  // glTF: opaque where alpha >= alphaCutoff
      int texCoord = 0;
      if (pbr.baseColorTexture.index >= 0) {
        const tinygltf::Texture& tex = model->textures[size_t(pbr.baseColorTexture.index)];
        if (tex.source < 0) return fail(where + ": the base colour texture has no image");
        const tinygltf::Image& img = model->images[size_t(tex.source)];
        if (img.image.empty() || img.width <= 0 || img.height <= 0)
          return fail(where + ": the base colour image is not loaded");
        const int bytes = img.bits == 16 ? 2 : 1;
        alpha.width = uint32_t(img.width), alpha.height = uint32_t(img.height);
        alpha.alpha.resize(size_t(img.width) * size_t(img.height));
        const int channel = img.component == 4 ? 3 : img.component == 2 ? 1 : -1;
        for (size_t t = 0; t < alpha.alpha.size(); ++t) {
          float a = 1.0f;
          if (channel >= 0) {
            const uint8_t* px =
                &img.image[(t * size_t(img.component) + size_t(channel)) * size_t(bytes)];
            a = bytes == 2 ? uint16_t(px[0] | px[1] << 8) / 65535.0f : px[0] / 255.0f;
          }
          alpha.alpha[t] = a * factor;
        }
        if (tex.sampler >= 0) {
          const tinygltf::Sampler& s = model->samplers[size_t(tex.sampler)];
          test.filter = s.magFilter == TINYGLTF_TEXTURE_FILTER_NEAREST
                            ? ommx::TextureFilter::kNearest
                            : ommx::TextureFilter::kBilinear;
          test.addressU = addressOf(s.wrapS), test.addressV = addressOf(s.wrapT);
        } else {
          test.addressU = test.addressV = ommx::TextureAddress::kRepeat;
        }
        texCoord = pbr.baseColorTexture.texCoord;
      } else {
        alpha.width = alpha.height = 1;
        alpha.alpha = {factor};
      }
      auto uvAttr = p.attributes.find("TEXCOORD_" + std::to_string(texCoord));
      if (uvAttr == p.attributes.end())
        return fail(where + ": no TEXCOORD_" + std::to_string(texCoord));
      std::vector<float> uvs;
      std::vector<uint32_t> indices;
      std::string error;
      if (!readUvs(*model, uvAttr->second, uvs, error)) return fail(where + ": " + error);
      if (p.indices >= 0 && !readIndices(*model, p.indices, indices, error))
        return fail(where + ": " + error);
      if (p.attributes.count("COLOR_0") && !quiet)
        std::fprintf(stderr, "ommx-bake: %s: COLOR_0 alpha is not part of the bake\n",
                     where.c_str());

      ommx::BakeOptions o = options;
      o.progress = [&](const ommx::BakeProgress& pr) {
        if (tty)
          std::fprintf(stderr, "\r%s: %u/%u triangles", where.c_str(), pr.trianglesDone,
                       pr.triangleCount);
        return !interrupted.load();
      };
      ommx::BakeMesh mesh{uvs, indices, {}, std::span(&alpha, 1)};
      auto result = ommx::bakeOpacityMicromap(mesh, test, o);
      if (tty) std::fputc('\n', stderr);
      if (!result) return fail(where + ": " + result.message());
      if (!quiet) std::fprintf(stderr, "%s: %s\n", where.c_str(), result->stats.summary().c_str());
      if (!debugPrefix.empty()) {
        const std::string png =
            debugPrefix + std::to_string(mi) + "_" + std::to_string(pi) + ".png";
        if (auto s = ommx::writeBakeDebugPng(png, mesh, test, *result); !s)
          return fail(s.message());
      }
      if (auto s = ommx::addGltfMicromap(*model, int(mi), int(pi), *result); !s)
        return fail(s.message());
      ++baked;
    }
  if (auto s = ommx::saveGltf(*model, output); !s) return fail(s.message());
  if (!quiet)
    std::fprintf(stderr, "ommx-bake: %d primitive(s) baked into %s\n", baked, output.c_str());
  return 0;
}
