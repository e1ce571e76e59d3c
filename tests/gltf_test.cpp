// glTF with EXT_mesh_opacity_micromap: bake an alpha-masked asset (API and
// ommx-bake), write it, read it back, and get the same micromaps; refuse
// malformed extensions with the JSON path of the problem.
#include <gtest/gtest.h>

#include "tinygltf_includes.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "ommx/assets/gltf_micromap.h"

using namespace ommx;
namespace fs = std::filesystem;

namespace {

// A 10x10-quad grid with a disc-shaped alpha texture and alphaMode MASK.
fs::path writeAsset(const fs::path& dir) {
  fs::create_directories(dir);
  const int n = 64;
  std::vector<uint8_t> rgba(n * n * 4);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      const double r = std::hypot((x + 0.5) / n - 0.5, (y + 0.5) / n - 0.5);
      uint8_t* p = &rgba[(y * n + x) * 4];
      p[0] = 30, p[1] = 160, p[2] = 40;
      p[3] = uint8_t(std::clamp(0.5 + (0.35 - r) * 20, 0.0, 1.0) * 255);
    }
  stbi_write_png((dir / "leaf.png").c_str(), n, n, 4, rgba.data(), n * 4);
  std::vector<float> pos, uv;
  std::vector<uint16_t> idx;
  for (int j = 0; j <= 10; ++j)
    for (int i = 0; i <= 10; ++i) {
      pos.insert(pos.end(), {i / 10.0f, j / 10.0f, 0});
      uv.insert(uv.end(), {i / 10.0f, j / 10.0f});
    }
  for (int j = 0; j < 10; ++j)
    for (int i = 0; i < 10; ++i) {
      const uint16_t a = uint16_t(j * 11 + i), b = a + 1, c = a + 11, d = c + 1;
      idx.insert(idx.end(), {a, b, c, b, d, c});
    }
  std::ofstream bin(dir / "grid.bin", std::ios::binary);
  bin.write(reinterpret_cast<const char*>(pos.data()), std::streamsize(pos.size() * 4));
  bin.write(reinterpret_cast<const char*>(uv.data()), std::streamsize(uv.size() * 4));
  bin.write(reinterpret_cast<const char*>(idx.data()), std::streamsize(idx.size() * 2));
  bin.close();
  const size_t posBytes = pos.size() * 4, uvBytes = uv.size() * 4, idxBytes = idx.size() * 2;
  nlohmann::json j = {
      {"asset", {{"version", "2.0"}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0}}}}},
      {"nodes", {{{"mesh", 0}}}},
      {"buffers", {{{"uri", "grid.bin"}, {"byteLength", posBytes + uvBytes + idxBytes}}}},
      {"bufferViews",
       {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", posBytes}},
        {{"buffer", 0}, {"byteOffset", posBytes}, {"byteLength", uvBytes}},
        {{"buffer", 0}, {"byteOffset", posBytes + uvBytes}, {"byteLength", idxBytes}}}},
      {"accessors",
       {{{"bufferView", 0},
         {"componentType", 5126},
         {"count", 121},
         {"type", "VEC3"},
         {"min", {0, 0, 0}},
         {"max", {1, 1, 0}}},
        {{"bufferView", 1}, {"componentType", 5126}, {"count", 121}, {"type", "VEC2"}},
        {{"bufferView", 2}, {"componentType", 5123}, {"count", 600}, {"type", "SCALAR"}}}},
      {"images", {{{"uri", "leaf.png"}}}},
      {"samplers",
       {{{"magFilter", 9729}, {"minFilter", 9729}, {"wrapS", 33071}, {"wrapT", 33071}}}},
      {"textures", {{{"source", 0}, {"sampler", 0}}}},
      {"materials",
       {{{"alphaMode", "MASK"},
         {"alphaCutoff", 0.5},
         {"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}}},
      {"meshes",
       {{{"primitives",
          {{{"attributes", {{"POSITION", 0}, {"TEXCOORD_0", 1}}},
            {"indices", 2},
            {"material", 0}}}}}}}};
  std::ofstream(dir / "leaf.gltf") << j.dump(1);
  return dir / "leaf.gltf";
}

void expectSameMicromaps(const GltfMicromaps& a, const BakeResult& bake) {
  ASSERT_EQ(a.micromaps.size(), 1u);
  ASSERT_EQ(a.primitives.size(), 1u);
  const Micromap& m = a.micromaps[0];
  auto direct = bake.micromap();
  ASSERT_TRUE(direct.ok());
  ASSERT_EQ(m.triangleCount(), direct->triangleCount());
  EXPECT_TRUE(
      std::equal(m.data().begin(), m.data().end(), direct->data().begin(), direct->data().end()));
  EXPECT_EQ(a.primitives[0].indices, bake.signedIndices);
}

}  // namespace

TEST(Gltf, BakeWriteReadRoundTrip) {
  const fs::path dir = fs::temp_directory_path() / "ommx_gltf_roundtrip";
  const fs::path asset = writeAsset(dir);
  auto model = loadGltf(asset.string());
  ASSERT_TRUE(model.ok()) << model.message();
  // Bake as ommx-bake would: alpha from the image, glTF's >= cutoff, clamp, bilinear.
  const tinygltf::Image& img = model->images[0];
  AlphaImage alpha =
      AlphaImage::fromUnorm8(uint32_t(img.width), uint32_t(img.height), img.image, 4, 3);
  std::vector<float> uvs(242);
  const auto& uvView = model->bufferViews[1];
  std::memcpy(uvs.data(), model->buffers[0].data.data() + uvView.byteOffset, uvs.size() * 4);
  std::vector<uint32_t> indices(600);
  const auto& iv = model->bufferViews[2];
  for (size_t i = 0; i < 600; ++i) {
    uint16_t x;
    std::memcpy(&x, model->buffers[0].data.data() + iv.byteOffset + 2 * i, 2);
    indices[i] = x;
  }
  AlphaTest test;
  test.compare = AlphaCompare::kGreaterEqual;
  BakeOptions o;
  o.subdivisionLevel = 4;
  auto bake = bakeOpacityMicromap({uvs, indices, {}, std::span(&alpha, 1)}, test, o);
  ASSERT_TRUE(bake.ok()) << bake.message();
  ASSERT_GT(bake->triangles.size(), 0u);
  ASSERT_GT(bake->stats.specialTriangles, 0u);
  ASSERT_TRUE(addGltfMicromap(*model, 0, 0, *bake).ok());
  for (const char* name : {"baked.gltf", "baked.glb"}) {
    ASSERT_TRUE(saveGltf(*model, (dir / name).string()).ok()) << name;
    auto back = loadGltf((dir / name).string());
    ASSERT_TRUE(back.ok()) << back.message();
    EXPECT_EQ(back->extensionsUsed, std::vector<std::string>{kGltfExtension});
    EXPECT_TRUE(back->extensionsRequired.empty());
    auto read = readGltfMicromaps(*back);
    ASSERT_TRUE(read.ok()) << read.message();
    expectSameMicromaps(*read, *bake);
    // Everything else survives: the material, the mesh, the image.
    EXPECT_EQ(back->materials[0].alphaMode, "MASK");
    EXPECT_EQ(back->accessors[2].count, 600u);
    EXPECT_EQ(back->images[0].width, 64);
  }

  // The command-line baker writes the same micromap.
  const std::string cmd = std::string(OMMX_BAKE_TOOL) + " " + asset.string() + " -o " +
                          (dir / "cli.gltf").string() + " --level 4 --quiet --debug-png " +
                          (dir / "debug_").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto cli = loadGltf((dir / "cli.gltf").string());
  ASSERT_TRUE(cli.ok()) << cli.message();
  auto cliRead = readGltfMicromaps(*cli);
  ASSERT_TRUE(cliRead.ok()) << cliRead.message();
  expectSameMicromaps(*cliRead, *bake);
  EXPECT_TRUE(fs::exists(dir / "debug_0_0.png"));
}

TEST(Gltf, MalformedExtensionsNameThePath) {
  const fs::path dir = fs::temp_directory_path() / "ommx_gltf_malformed";
  auto model = loadGltf(writeAsset(dir).string());
  ASSERT_TRUE(model.ok());
  std::vector<float> uvs(242, 0.5f);
  BakeOptions o;
  o.specialIndices = false;
  std::vector<uint32_t> idx(600);
  for (size_t i = 0; i < 600; ++i) idx[i] = uint32_t(i % 121);
  AlphaImage stripes{2, 1, {0.0f, 1.0f}};
  for (size_t i = 0; i < 121; ++i) uvs[2 * i] = float(i % 11) / 10.0f;
  auto bake = bakeOpacityMicromap({uvs, idx, {}, std::span(&stripes, 1)}, AlphaTest{}, o);
  ASSERT_TRUE(bake.ok()) << bake.message();
  ASSERT_TRUE(addGltfMicromap(*model, 0, 0, *bake).ok());
  ASSERT_TRUE(readGltfMicromaps(*model).ok());

  auto expectError = [&](auto mutate, const std::string& fragment) {
    tinygltf::Model copy = *model;
    mutate(copy);
    auto r = readGltfMicromaps(copy);
    ASSERT_FALSE(r.ok()) << fragment;
    EXPECT_NE(r.message().find(fragment), std::string::npos) << r.message();
  };
  using tinygltf::Value;
  auto rootMap = [](tinygltf::Model& m) -> Value::Object {
    return m.extensions[kGltfExtension].Get("micromaps").Get(0).Get<Value::Object>();
  };
  auto setRootMap = [](tinygltf::Model& m, Value::Object o) {
    Value::Object root = m.extensions[kGltfExtension].Get<Value::Object>();
    root["micromaps"] = Value(Value::Array{Value(o)});
    m.extensions[kGltfExtension] = Value(root);
  };
  expectError(
      [&](tinygltf::Model& m) {
        auto o = rootMap(m);
        o.erase("usageLevels");
        setRootMap(m, o);
      },
      "extensions.EXT_mesh_opacity_micromap.micromaps[0]: missing \"usageLevels\"");
  expectError(
      [&](tinygltf::Model& m) {
        auto o = rootMap(m);
        o["triangles"] = Value(99);
        setRootMap(m, o);
      },
      "extensions.EXT_mesh_opacity_micromap.micromaps[0].triangles: bufferView 99 does not exist");
  expectError(
      [&](tinygltf::Model& m) {
        auto o = rootMap(m);
        o["usageFormats"] = Value(Value::Array{Value(3)});
        setRootMap(m, o);
      },
      "micromaps[0]: usageCounts[0]: unknown format 3");
  expectError(
      [&](tinygltf::Model& m) {
        auto o = rootMap(m);
        o["usageCounts"] = Value(Value::Array{Value(1000)});
        setRootMap(m, o);
      },
      "micromaps[0].triangles: ");
  auto prim = [](tinygltf::Model& m) -> Value::Object {
    return m.meshes[0].primitives[0].extensions[kGltfExtension].Get<Value::Object>();
  };
  expectError(
      [&](tinygltf::Model& m) {
        auto p = prim(m);
        p["micromap"] = Value(4);
        m.meshes[0].primitives[0].extensions[kGltfExtension] = Value(p);
      },
      "meshes[0].primitives[0].extensions.EXT_mesh_opacity_micromap.micromap: 4 does not exist");
  expectError(
      [&](tinygltf::Model& m) {
        auto p = prim(m);
        p["micromapBaseTriangle"] = Value(100000);
        m.meshes[0].primitives[0].extensions[kGltfExtension] = Value(p);
      },
      "micromapIndices[0]: ");
  expectError([&](tinygltf::Model& m) { m.accessors.back().byteOffset = size_t(1) << 62; },
              "micromapIndices: the accessor's data runs past its bufferView");
  expectError([&](tinygltf::Model& m) { m.accessors.back().count = 7; },
              "micromapIndices: 7 indices for a primitive of 200 triangles");
  expectError(
      [&](tinygltf::Model& m) { m.accessors.back().componentType = TINYGLTF_COMPONENT_TYPE_FLOAT; },
      "micromapIndices: componentType 5126 is not an 8-, 16- or 32-bit integer");
  expectError(
      [&](tinygltf::Model& m) {
        auto p = prim(m);
        p.erase("micromapIndices");
        m.meshes[0].primitives[0].extensions[kGltfExtension] = Value(p);
      },
      "missing \"micromapIndices\"");
}
