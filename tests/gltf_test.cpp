// glTF with EXT_mesh_opacity_micromap: bake an alpha-masked asset (API and
// ommx-bake), write it, read it back, and get the same micromaps; refuse
// malformed extensions with the JSON path of the problem.
#include <gtest/gtest.h>

#include "tinygltf_includes.h"

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "ommx/assets/gltf_micromap.h"

using namespace ommx;
namespace fs = std::filesystem;

namespace {

// A folder of this test's own: ctest runs the cases of one binary as
// separate processes at once, so a shared name would let two of them
// rewrite each other's files.
fs::path scratchDir(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return fs::temp_directory_path() /
         (name + "_" + (info ? std::string(info->name()) : "") + "_" + std::to_string(getpid()));
}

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
  const fs::path dir = scratchDir("ommx_gltf_roundtrip");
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

  // Without --level: automatic levels, reported as a histogram over every
  // triangle of the primitive (600 indices: 200 triangles).
  const std::string autoCmd = std::string(OMMX_BAKE_TOOL) + " " + asset.string() + " -o " +
                              (dir / "auto.gltf").string() + " 2> " + (dir / "auto.log").string();
  ASSERT_EQ(std::system(autoCmd.c_str()), 0) << autoCmd;
  std::ifstream log(dir / "auto.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  const std::string marker = "levels chosen (level:triangles):";
  const size_t at = text.find(marker);
  ASSERT_NE(at, std::string::npos) << text;
  std::istringstream histogram(text.substr(at + marker.size(), text.find('\n', at) - at));
  uint32_t level = 0, count = 0, total = 0;
  char colon = 0;
  while (histogram >> level >> colon >> count) total += count;
  EXPECT_EQ(total, 200u) << text;
  auto autoModel = loadGltf((dir / "auto.gltf").string());
  ASSERT_TRUE(autoModel.ok()) << autoModel.message();
  ASSERT_TRUE(readGltfMicromaps(*autoModel).ok());
}

TEST(Gltf, MalformedExtensionsNameThePath) {
  const fs::path dir = scratchDir("ommx_gltf_malformed");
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

// ---- Malformed assets: each is refused with its JSON path, none
// crashes, hangs or runs out of memory.

namespace {

nlohmann::json readJson(const fs::path& p) { return nlohmann::json::parse(std::ifstream(p)); }

// Writes `doc` beside the asset's files (so grid.bin and leaf.png resolve)
// and loads it.
Result<tinygltf::Model> loadEdited(const fs::path& dir, const nlohmann::json& doc,
                                   const char* name = "edited.gltf") {
  std::ofstream(dir / name) << doc.dump(1);
  return loadGltf((dir / name).string());
}

std::vector<uint8_t> readBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class GltfMalformed : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratchDir("ommx_gltf_malformed_files");
    doc_ = readJson(writeAsset(dir_));
  }
  // Loading (and, when loading succeeds, reading the bake input) fails with
  // a message containing `fragment`, on one line.
  void expectRefused(const nlohmann::json& doc, const std::string& fragment) {
    auto model = loadEdited(dir_, doc);
    std::string message;
    if (!model.ok()) {
      message = model.message();
    } else {
      auto input = readGltfBakeInput(*model, 0, 0);
      ASSERT_FALSE(input.ok()) << "accepted; expected: " << fragment;
      message = input.message();
    }
    EXPECT_NE(message.find(fragment), std::string::npos) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  }
  fs::path dir_;
  nlohmann::json doc_;
};

}  // namespace

TEST_F(GltfMalformed, SamplerArrayRemovedWhileTheTextureNamesOne) {
  doc_.erase("samplers");
  expectRefused(doc_, "textures[0].sampler: 0 does not exist (0 samplers)");
}

TEST_F(GltfMalformed, TextureSourceAndSamplerPastTheEnd) {
  nlohmann::json d = doc_;
  d["textures"][0]["source"] = 5;
  expectRefused(d, "textures[0].source: 5 does not exist (1 images)");
  d = doc_;
  d["textures"][0]["sampler"] = 7;
  expectRefused(d, "textures[0].sampler: 7 does not exist (1 samplers)");
}

TEST_F(GltfMalformed, ImagesOrTexturesMissingWhileReferenced) {
  nlohmann::json d = doc_;
  d.erase("images");
  expectRefused(d, "textures[0].source: 0 does not exist (0 images)");
  d = doc_;
  d.erase("textures");
  expectRefused(
      d, "materials[0].pbrMetallicRoughness.baseColorTexture.index: 0 does not exist (0 textures)");
}

TEST_F(GltfMalformed, NonIntegerByteOffset) {
  // tinygltf alone drops the property and reads from offset 0.
  doc_["bufferViews"][1]["byteOffset"] = 3.5;
  expectRefused(doc_, "bufferViews[1].byteOffset: expected an integer, got 3.5");
}

TEST_F(GltfMalformed, NegativeAndOverflowingCountsAndOffsets) {
  nlohmann::json d = doc_;
  d["accessors"][1]["byteOffset"] = -8;
  expectRefused(d, "accessors[1].byteOffset: -8 is negative");
  d = doc_;
  d["accessors"][2]["count"] = 4294967295u;
  expectRefused(d,
                "accessors[2]: 4294967295 elements of 2 bytes from byteOffset 0 run past the end");
  d = doc_;
  d["bufferViews"][2]["byteLength"] = 4294967295u;
  expectRefused(d, "bufferViews[2]: [");
  d = doc_;
  for (int a : {0, 1}) {  // zeros without a buffer: only the count says how many
    d["accessors"][a].erase("bufferView");
    d["accessors"][a]["count"] = 4000000000u;
  }
  d["meshes"][0]["primitives"][0].erase("indices");
  expectRefused(d, "accessors[1].count: 4000000000 elements without a bufferView (all zeros)");
  d = doc_;
  d["accessors"][1]["byteOffset"] = 2;  // FLOAT components need 4-byte alignment
  expectRefused(d, "accessors[1].byteOffset: 2 is not a multiple of the 4-byte component size");
  d = doc_;
  d["bufferViews"][1]["byteStride"] = 6;
  expectRefused(d, "bufferViews[1].byteStride: 6 is not a multiple of 4");
}

TEST_F(GltfMalformed, ReferencesFromNodesMeshesAndPrimitives) {
  nlohmann::json d = doc_;
  d["nodes"][0]["mesh"] = 3;
  expectRefused(d, "nodes[0].mesh: 3 does not exist (1 meshes)");
  d = doc_;
  d["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 9;
  expectRefused(d, "meshes[0].primitives[0].attributes.TEXCOORD_0: 9 does not exist (3 accessors)");
  d = doc_;
  d["accessors"][1]["count"] = 100;
  expectRefused(d,
                "meshes[0].primitives[0].attributes: attributes differ in count (POSITION 121, "
                "TEXCOORD_0 100)");
  d = doc_;
  d["meshes"][0]["primitives"][0]["material"] = 1;
  expectRefused(d, "meshes[0].primitives[0].material: 1 does not exist (1 materials)");
  d = doc_;
  d["accessors"][0]["bufferView"] = 3;
  expectRefused(d, "accessors[0].bufferView: 3 does not exist (3 bufferViews)");
  d = doc_;
  d["bufferViews"][0]["buffer"] = 1;
  expectRefused(d, "bufferViews[0].buffer: 1 does not exist (1 buffers)");
  d = doc_;
  d["extensions"]["EXT_mesh_opacity_micromap"] = {
      {"micromaps", {{{"data", 0}, {"triangles", 40}}}}};
  expectRefused(d,
                "extensions.EXT_mesh_opacity_micromap.micromaps[0].triangles: 40 does not exist");
}

TEST_F(GltfMalformed, DataUrisAndNesting) {
  nlohmann::json d = doc_;
  d["buffers"][0]["uri"] = "data:application/octet-stream;base64,AAAA";
  expectRefused(d, "buffers[0].uri: the data URI holds 3 bytes, but byteLength is");
  d["buffers"][0]["uri"] = "data:application/octet-stream;base64,AA*A";
  expectRefused(d, "buffers[0].uri: character 2 of the base64 data is not base64");
  d["buffers"][0]["uri"] = "data:text/html;base64,AAAA";
  expectRefused(d, "buffers[0].uri: a data URI must start with one of");
  d = doc_;
  nlohmann::json deep = 1;
  for (int i = 0; i < 1000; ++i) deep = nlohmann::json::array({std::move(deep)});
  d["extras"] = std::move(deep);
  expectRefused(d, "glTF: nested deeper than 64 levels");
}

TEST_F(GltfMalformed, TextureWithoutSamplerRepeats) {
  // The asset's sampler clamps both axes; without it glTF's default applies.
  auto clamped = loadEdited(dir_, doc_);
  ASSERT_TRUE(clamped.ok()) << clamped.message();
  auto withSampler = readGltfBakeInput(*clamped, 0, 0);
  ASSERT_TRUE(withSampler.ok()) << withSampler.message();
  EXPECT_EQ(withSampler->test.addressU, TextureAddress::kClampToEdge);
  doc_["textures"][0].erase("sampler");
  doc_.erase("samplers");
  auto model = loadEdited(dir_, doc_);
  ASSERT_TRUE(model.ok()) << model.message();
  auto input = readGltfBakeInput(*model, 0, 0);
  ASSERT_TRUE(input.ok()) << input.message();
  EXPECT_TRUE(input->bake);
  EXPECT_EQ(input->test.addressU, TextureAddress::kRepeat);
  EXPECT_EQ(input->test.addressV, TextureAddress::kRepeat);
  EXPECT_EQ(input->test.filter, TextureFilter::kBilinear);
  EXPECT_EQ(input->uvs.size(), 242u);
  EXPECT_EQ(input->indices.size(), 600u);
}

TEST_F(GltfMalformed, GlbChunksAndTruncation) {
  // A .glb with a BIN chunk (tinygltf writes data URIs instead), its image in
  // a bufferView and no sampler (tests/data/gltf/make_seeds.py).
  const std::vector<uint8_t> glb = readBytes(fs::path(OMMX_TESTDATA_DIR) / "gltf" / "leaf.glb");
  auto whole = loadGltfFromMemory(glb, true, dir_.string());
  ASSERT_TRUE(whole.ok()) << whole.message();
  auto input = readGltfBakeInput(*whole, 0, 0);
  ASSERT_TRUE(input.ok()) << input.message();
  EXPECT_EQ(input->test.addressU, TextureAddress::kRepeat);
  EXPECT_EQ(input->alpha.width, 8u);
  auto refused = [&](std::vector<uint8_t> bytes, const std::string& fragment) {
    auto r = loadGltfFromMemory(bytes, true, dir_.string());
    ASSERT_FALSE(r.ok()) << fragment;
    EXPECT_NE(r.message().find(fragment), std::string::npos) << r.message();
  };
  std::vector<uint8_t> cut(glb.begin(), glb.end() - 100);
  refused(cut, "glb: the header's length is " + std::to_string(glb.size()) +
                   " bytes, but the file has " + std::to_string(cut.size()) + " (truncated)");
  // The BIN chunk claims more than the file holds; the header length is
  // consistent, so only the chunk length gives it away (tinygltf 2.7 would
  // read 8 bytes past the end).
  uint32_t jsonLength;
  std::memcpy(&jsonLength, glb.data() + 12, 4);
  std::vector<uint8_t> longBin = glb;
  const uint32_t binLength = uint32_t(glb.size() - 20 - jsonLength);  // header included
  std::memcpy(longBin.data() + 20 + jsonLength, &binLength, 4);
  refused(longBin, "glb: chunk 1 at byte " + std::to_string(20 + jsonLength) + ": its length " +
                       std::to_string(binLength) + " runs past the end of the file");
  refused(std::vector<uint8_t>(glb.begin(), glb.begin() + 10), "shorter than the 12-byte header");
  std::vector<uint8_t> badMagic = glb;
  badMagic[0] = 'x';
  refused(badMagic, "does not start with the magic");
}

TEST_F(GltfMalformed, GlbBufferOfZeroBytes) {
  // tinygltf 2.7 throws std::out_of_range on a zero-length BIN-chunk buffer.
  std::vector<uint8_t> glb = readBytes(fs::path(OMMX_TESTDATA_DIR) / "gltf" / "leaf.glb");
  uint32_t jsonLength;
  std::memcpy(&jsonLength, glb.data() + 12, 4);
  auto doc = nlohmann::json::parse(glb.begin() + 20, glb.begin() + 20 + jsonLength);
  doc["buffers"][0]["byteLength"] = 0;
  std::string text = doc.dump();
  text.resize(jsonLength, ' ');  // same length: the chunk layout stays valid
  ASSERT_EQ(text.size(), jsonLength);
  std::memcpy(glb.data() + 20, text.data(), jsonLength);
  auto r = loadGltfFromMemory(glb, true, dir_.string());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("buffers[0].byteLength: 0 is outside 1.."), std::string::npos)
      << r.message();
}

TEST_F(GltfMalformed, ImagesTooLargeAreRefusedBeforeDecoding) {
  GltfLoadOptions o;
  o.maxImageTexels = 1000;  // the asset's image has 64 x 64
  auto r = loadGltf((dir_ / "leaf.gltf").string(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("images[0]: 64x64 = 4096 texels, above the limit of 1000"),
            std::string::npos)
      << r.message();
}

TEST_F(GltfMalformed, BakesThatWouldExhaustMemoryOrTimeAreRefusedUpFront) {
  auto model = loadEdited(dir_, doc_);
  ASSERT_TRUE(model.ok());
  auto input = readGltfBakeInput(*model, 0, 0);
  ASSERT_TRUE(input.ok());
  BakeOptions o;
  o.subdivisionLevel = 12;  // 16M micro-triangles for each of 200 distinct triangles: 3.3 GB
  auto r = bakeOpacityMicromap(input->mesh(), input->test, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("200 distinct triangles at levels up to 12 need 3355"),
            std::string::npos)
      << r.message();
  EXPECT_NE(r.message().find("above the limit of 2147483648"), std::string::npos) << r.message();
  // A far-away UV (the 3.5-byteOffset asset read floats as UVs) would make
  // one micro-triangle cover billions of texels.
  input->uvs[5] = 1e9f;
  o.subdivisionLevel = 2;
  r = bakeOpacityMicromap(input->mesh(), input->test, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("UV of vertex 2 is 1000000000.000000, more than 2^30 texels"),
            std::string::npos)
      << r.message();
}

TEST_F(GltfMalformed, TheBakerNamesTheFileAndPathOnOneLine) {
  doc_.erase("samplers");
  std::ofstream(dir_ / "nosampler.gltf") << doc_.dump(1);
  const std::string out = (dir_ / "err.txt").string();
  const std::string cmd = std::string(OMMX_BAKE_TOOL) + " " + (dir_ / "nosampler.gltf").string() +
                          " -o " + (dir_ / "never.gltf").string() + " 2>" + out;
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  std::ifstream in(out);
  std::string line, more;
  std::getline(in, line);
  EXPECT_FALSE(std::getline(in, more)) << "a second line: " << more;
  EXPECT_NE(line.find("nosampler.gltf: textures[0].sampler: 0 does not exist"), std::string::npos)
      << line;
  EXPECT_FALSE(fs::exists(dir_ / "never.gltf"));
  for (const char* bad :
       {"--level 3.5", "--level -1", "--threads 0", "--budget 1e999", "--level 5x"}) {
    const std::string c = std::string(OMMX_BAKE_TOOL) + " " + (dir_ / "leaf.gltf").string() +
                          " -o " + (dir_ / "never.gltf").string() + " " + bad + " 2>" + out;
    const int s = std::system(c.c_str());
    EXPECT_TRUE(WIFEXITED(s) && WEXITSTATUS(s) == 1) << bad;
    std::ifstream e(out);
    std::string msg;
    std::getline(e, msg);
    const std::string option = std::string(bad).substr(0, std::string(bad).find(' '));
    EXPECT_EQ(msg.rfind("ommx-bake: " + option + ": '", 0), 0u) << bad << ": " << msg;
  }
}

TEST_F(GltfMalformed, ABakeOfOnlySpecialIndicesWritesAnAssetThatLoads) {
  // Found by the fuzzer: every triangle fully transparent left no micromap
  // triangles, and addGltfMicromap wrote zero-length buffer views, which
  // glTF forbids, so the baked asset did not load again.
  doc_["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = {1, 1, 1, 0};
  auto model = loadEdited(dir_, doc_);
  ASSERT_TRUE(model.ok()) << model.message();
  auto input = readGltfBakeInput(*model, 0, 0);
  ASSERT_TRUE(input.ok()) << input.message();
  BakeOptions o;
  o.subdivisionLevel = 2;
  auto bake = bakeOpacityMicromap(input->mesh(), input->test, o);
  ASSERT_TRUE(bake.ok()) << bake.message();
  ASSERT_TRUE(bake->triangles.empty());
  ASSERT_TRUE(addGltfMicromap(*model, 0, 0, *bake).ok());
  for (const char* name : {"special.gltf", "special.glb"}) {
    ASSERT_TRUE(saveGltf(*model, (dir_ / name).string()).ok());
    auto back = loadGltf((dir_ / name).string());
    ASSERT_TRUE(back.ok()) << back.message();
    auto read = readGltfMicromaps(*back);
    ASSERT_TRUE(read.ok()) << read.message();
    EXPECT_TRUE(read->micromaps.empty());
    ASSERT_EQ(read->primitives.size(), 1u);
    EXPECT_EQ(read->primitives[0].micromap, -1);
    EXPECT_EQ(read->primitives[0].indices, std::vector<int64_t>(200, -1));  // FULLY_TRANSPARENT
  }
  // The fuzzer's input itself (tests/data/gltf) bakes and writes the same way.
  const fs::path fuzzInput = fs::path(OMMX_TESTDATA_DIR) / "gltf" / "fuzz_all_special.gltf";
  const std::string cmd = std::string(OMMX_BAKE_TOOL) + " " + fuzzInput.string() + " -o " +
                          (dir_ / "fuzz_baked.glb").string() + " --level 1 --quiet";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto baked = loadGltf((dir_ / "fuzz_baked.glb").string());
  ASSERT_TRUE(baked.ok()) << baked.message();
  EXPECT_TRUE(readGltfMicromaps(*baked).ok());
}

TEST_F(GltfMalformed, AnImageThatWasNotDecodedKeepsItsReferenceWhenWritten) {
  // Found by the fuzzer: tinygltf wrote an image it had not decoded (a
  // missing file, named other than .png/.jpg/.bmp) into a .glb as
  // {"bufferView": -1, "mimeType": ""}, which
  // does not load again.
  doc_["images"].push_back({{"uri", "missing.webp"}});
  auto model = loadEdited(dir_, doc_);
  ASSERT_TRUE(model.ok()) << model.message();
  ASSERT_TRUE(model->images[1].image.empty());
  ASSERT_TRUE(saveGltf(*model, (dir_ / "undecoded.glb").string()).ok());
  auto back = loadGltf((dir_ / "undecoded.glb").string());
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ(back->images[1].uri, "missing.webp");
  EXPECT_EQ(back->images[0].width, 64);  // the decoded one is embedded
  auto glb = gltfToGlb(*model);
  ASSERT_TRUE(glb.ok()) << glb.message();
  EXPECT_TRUE(loadGltfFromMemory({reinterpret_cast<const uint8_t*>(glb->data()), glb->size()}, true,
                                 dir_.string())
                  .ok());
  // The fuzzer's input: bake, write, load again.
  const fs::path fuzzInput = fs::path(OMMX_TESTDATA_DIR) / "gltf" / "fuzz_undecoded_image.gltf";
  const std::string cmd = std::string(OMMX_BAKE_TOOL) + " " + fuzzInput.string() + " -o " +
                          (dir_ / "fuzz_undecoded.glb").string() + " --level 1 --quiet";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto baked = loadGltf((dir_ / "fuzz_undecoded.glb").string());
  ASSERT_TRUE(baked.ok()) << baked.message();
}

TEST_F(GltfMalformed, EmptyObjectsAreWrittenAsObjects) {
  // Found by the fuzzer: tinygltf writes an element whose properties all have
  // default values (here a scene without nodes and an empty node) as null.
  doc_["scenes"] = nlohmann::json::array({nlohmann::json::object()});
  doc_["nodes"].push_back(nlohmann::json::object());
  auto model = loadEdited(dir_, doc_);
  ASSERT_TRUE(model.ok()) << model.message();
  for (const char* name : {"empty.gltf", "empty.glb"}) {
    ASSERT_TRUE(saveGltf(*model, (dir_ / name).string()).ok()) << name;
    auto back = loadGltf((dir_ / name).string());
    ASSERT_TRUE(back.ok()) << name << ": " << back.message();
    EXPECT_EQ(back->scenes.size(), 1u);
    EXPECT_EQ(back->nodes.size(), 2u);
  }
  auto glb = gltfToGlb(*model);
  ASSERT_TRUE(glb.ok());
  EXPECT_TRUE(loadGltfFromMemory({reinterpret_cast<const uint8_t*>(glb->data()), glb->size()}, true,
                                 dir_.string())
                  .ok());
  // The fuzzer's input ("ZZZZZnodes" leaves its scene empty).
  const fs::path fuzzInput = fs::path(OMMX_TESTDATA_DIR) / "gltf" / "fuzz_empty_scene.gltf";
  const std::string cmd = std::string(OMMX_BAKE_TOOL) + " " + fuzzInput.string() + " -o " +
                          (dir_ / "fuzz_empty.glb").string() + " --level 1 --quiet";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto baked = loadGltf((dir_ / "fuzz_empty.glb").string());
  ASSERT_TRUE(baked.ok()) << baked.message();
}

// Bakes the first primitive of tests/data/gltf/`file` with `o` on one
// thread; `seconds` the bake's wall time (for hang guards).
void bakeTimed(const std::string& file, BakeOptions o, Result<BakeResult>& bake, double& seconds) {
  auto model = loadGltf((fs::path(OMMX_TESTDATA_DIR) / "gltf" / file).string());
  ASSERT_TRUE(model.ok()) << model.message();
  auto input = readGltfBakeInput(*model, 0, 0);
  ASSERT_TRUE(input.ok()) << input.message();
  ASSERT_TRUE(input->bake);
  o.threads = 1;
  const auto start = std::chrono::steady_clock::now();
  bake = bakeOpacityMicromap(input->mesh(), input->test, o);
  seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(bake.ok()) << bake.message();
}

TEST(GltfFuzzFound, FarApartUvsDoNotOverflowTheRegionSize) {
  // Found by the fuzzer (UBSan): UVs millions of texels apart made the
  // baker's texel-cell count of a region overflow int, which then passed for
  // a small region and was decided cell by cell (3.7 s for 8 triangles at
  // level 3, 0.01 s since). The file also seeds the fuzzer's corpus, where
  // UBSan catches the overflow itself.
  BakeOptions o;
  o.subdivisionLevel = 3;
  Result<BakeResult> bake = Status::error("not baked");
  double seconds = 0;
  ASSERT_NO_FATAL_FAILURE(bakeTimed("fuzz_far_uvs.gltf", o, bake, seconds));
  EXPECT_EQ(bake->stats.microTriangles, 8u * 64u);
  EXPECT_LT(seconds, 1.5) << "a hang guard (100x the fixed time), not a benchmark";
}

TEST(GltfFuzzFound, ASliverTheCoarseBoundsNeverDecideBakesInBoundedTime) {
  // Found by the fuzzer: a triangle whose refinement kept splitting 4-way
  // (up to 4^24 steps) made ommx-bake run for minutes at level 3.
  BakeOptions o;
  o.automaticLevel = true;
  o.maxSubdivisionLevel = 3;
  Result<BakeResult> bake = Status::error("not baked");
  double seconds = 0;
  ASSERT_NO_FATAL_FAILURE(bakeTimed("fuzz_refine_hang.gltf", o, bake, seconds));
  EXPECT_LT(seconds, 5.0);
}
