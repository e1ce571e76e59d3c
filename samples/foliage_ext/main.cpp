// foliage-ext: ommx-demo's foliage frame rendered by a program that knows
// only Vulkan and VK_EXT_opacity_micromap. It includes no ommx header and
// links no ommx library (rawvk is Vulkan alone); on a device without the
// extension, VK_LAYER_OMMX_opacity_micromap provides it. The micromap comes
// baked, in the extension's build-input structures, from
// `ommx-demo --export` (docs/foliage-scene.md): baking belongs to the asset
// tools, not to the renderer.
//
//   foliage-ext SCENE.bin [-o OUT.png] [--force-2-state] [--validation]
//
// The image is the one ommx-demo writes as ommx.png (ommx_2state.png with
// --force-2-state), byte for byte, when the layer's answers are the native
// extension's. The forced 2-state picture is the one that shows the
// micromaps at work: the default frame alpha-tests what the micromap leaves
// unknown, so it matches the alpha-tested frame however the micromaps fare.
#include <stb_image_write.h>

#include <array>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

#include "kFoliageSampleSpv.h"
#include "rawvk/acceleration.h"
#include "rawvk/compute.h"
#include "rawvk/device.h"
#include "rawvk/image.h"
#include "rawvk/layer_path.h"
#include "scene_file.h"

namespace {

const char* kUsage = R"(Usage: foliage-ext SCENE.bin [-o OUT.png] [--force-2-state] [--validation]

Renders the foliage scene that `ommx-demo --export SCENE.bin` wrote, with ray queries over
acceleration structures whose card geometry carries a VK_EXT_opacity_micromap micromap,
and writes the image (default foliage_ext.png). The extension comes from the driver or from
VK_LAYER_OMMX_opacity_micromap, found next to this program (build/layer) or at the install
location.
  --force-2-state  trace every ray with gl_RayFlagsForceOpacityMicromap2StateEXT (unknown
                   micro-triangles count as known: ommx-demo's ommx_2state.png)
  --validation     VK_LAYER_KHRONOS_validation below the ommx layer; any message is an error
)";

// Params::extraRayFlags in samples/shaders/foliage.comp (five vec4, width, height).
constexpr size_t kExtraRayFlagsOffset = 88;
constexpr uint32_t kRayFlagsForceOpacityMicromap2State = 0x400;

// The card geometry's micromap binding: the application's index buffer,
// and the histogram of the micromap triangles it references, which the
// extension takes as the size-query input.
rawvk::MicromapBinding cardMicromap(const foliage::Scene& s) {
  rawvk::MicromapBinding b;
  b.indexType = s.indexType;
  b.indices = s.indices;
  b.indexStride = s.indexType == VK_INDEX_TYPE_UINT16 ? 2 : 4;
  b.micromap = 0;
  for (uint32_t t = 0; t < s.cardTriangles(); ++t) {
    uint32_t index = 0;
    std::memcpy(&index, s.indices.data() + t * b.indexStride, b.indexStride);
    const uint32_t firstSpecial = b.indexStride == 2 ? 0xFFFCu : 0xFFFFFFFCu;
    if (index >= firstSpecial || index >= s.triangles.size()) continue;
    const VkMicromapTriangleEXT& tri = s.triangles[index];
    bool found = false;
    for (VkMicromapUsageEXT& u : b.usage)
      if (u.subdivisionLevel == tri.subdivisionLevel && u.format == tri.format)
        ++u.count, found = true;
    if (!found) b.usage.push_back({1, tri.subdivisionLevel, tri.format});
  }
  return b;
}

VkAccelerationStructureInstanceKHR instance(VkDeviceAddress blas, uint32_t customIndex) {
  VkAccelerationStructureInstanceKHR i{};
  i.transform.matrix[0][0] = i.transform.matrix[1][1] = i.transform.matrix[2][2] = 1.0f;
  i.instanceCustomIndex = customIndex;
  i.mask = 0xFF;
  i.accelerationStructureReference = blas;
  return i;
}

std::vector<uint32_t> render(const foliage::Scene& s, bool force2State, bool validation) {
  rawvk::DeviceOptions options;
  options.validation = validation;
  rawvk::Device device(options);
  std::printf("device: %s, %s from %s\n", device.deviceName.c_str(), rawvk::kOmmxLayerName,
              device.layerSource.c_str());

  rawvk::SceneBuilder builder(device);
  builder.addMicromap({s.usage, s.triangles, s.data});
  rawvk::GeometryDesc cards;
  cards.vertices = s.cardPositions;  // non-opaque: the micromap and the alpha test decide
  cards.micromap = cardMicromap(s);
  const uint32_t cardsBlas =
      builder.addBlas({cards}, VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR);
  std::vector<rawvk::GeometryDesc> environment;
  for (const auto& g : s.environment) {
    rawvk::GeometryDesc d;
    d.flags = VK_GEOMETRY_OPAQUE_BIT_KHR;
    d.vertices = g;
    environment.push_back(std::move(d));
  }
  const uint32_t envBlas =
      builder.addBlas(environment, VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR);
  // Custom index 1 marks the cards for the shader's alpha test.
  rawvk::TopLevel tlas(device, {instance(builder.blasAddress(cardsBlas), 1),
                                instance(builder.blasAddress(envBlas), 0)});
  VkCommandBuffer cb = device.begin();
  builder.record(cb);
  tlas.record(cb);
  device.submitAndWait(cb);

  const uint32_t pixels = s.width * s.height;
  constexpr VkBufferUsageFlags kStorage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
  rawvk::Buffer* uvs = device.buffer(s.cardUvs.size() * 4, kStorage, "card UVs", s.cardUvs.data());
  rawvk::Buffer* alpha = device.buffer(s.alpha.size() * 4, kStorage, "alpha", s.alpha.data());
  rawvk::Buffer* image = device.buffer(size_t(pixels) * 4, kStorage, "image");
  rawvk::Buffer* stats = device.buffer(size_t(pixels) * 16, kStorage, "statistics");
  rawvk::SampledImage texture(device, s.alphaSize, s.alphaSize, s.alpha);
  const VkDescriptorType kBuffer = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  std::vector<rawvk::Binding> bindings = {
      {0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, tlas.handle()},
      {1, kBuffer, uvs->buffer},
      {2, kBuffer, alpha->buffer},
      {3, kBuffer, image->buffer},
      {4, kBuffer, stats->buffer},
      {5, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_NULL_HANDLE, VK_NULL_HANDLE, texture.view(),
       texture.sampler()}};
  // The module as compiled; the layer (or a native driver) handles its ray queries.
  rawvk::ComputeProgram program(device, kFoliageSampleSpv, bindings, uint32_t(s.params.size()));
  std::array<uint8_t, 96> params = s.params;
  const uint32_t extraFlags = force2State ? kRayFlagsForceOpacityMicromap2State : 0;
  std::memcpy(params.data() + kExtraRayFlagsOffset, &extraFlags, 4);
  cb = device.begin();
  program.record(cb, params.data(), (s.width + 7) / 8, (s.height + 7) / 8);
  rawvk::memoryBarrier(cb, VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT,
                       VK_ACCESS_2_SHADER_STORAGE_WRITE_BIT, VK_PIPELINE_STAGE_2_HOST_BIT,
                       VK_ACCESS_2_HOST_READ_BIT);
  device.submitAndWait(cb);
  const auto messages = device.messages();
  for (const auto& m : messages) std::fprintf(stderr, "validation: %s\n", m.c_str());
  if (!messages.empty()) throw rawvk::Error("the validation layer reported problems");
  // The shader counts, per pixel, the candidates its loop saw and its rays:
  // with micromaps applied only unknown micro-triangles reach the alpha test.
  uint64_t candidates = 0, rays = 0;
  for (uint32_t i = 0; i < pixels; ++i) {
    candidates += stats->as<uint32_t>()[4 * i];
    rays += stats->as<uint32_t>()[4 * i + 2];
  }
  std::printf("%llu rays, %.2f candidates per ray reached the shader's alpha test\n",
              (unsigned long long)rays, rays ? double(candidates) / double(rays) : 0.0);
  return std::vector<uint32_t>(image->as<uint32_t>(), image->as<uint32_t>() + pixels);
}

}  // namespace

int main(int argc, char** argv) {
  std::string scenePath, out = "foliage_ext.png";
  bool validation = false, force2State = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "-o" && i + 1 < argc) {
      out = argv[++i];
    } else if (a == "--validation") {
      validation = true;
    } else if (a == "--force-2-state") {
      force2State = true;
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "foliage-ext: unknown or incomplete option '%s' (see --help)\n",
                   a.c_str());
      return 1;
    } else if (scenePath.empty()) {
      scenePath = a;
    } else {
      std::fprintf(stderr, "foliage-ext: more than one scene file\n");
      return 1;
    }
  }
  if (scenePath.empty()) {
    std::fprintf(stderr, "foliage-ext: no scene file (see --help)\n");
    return 1;
  }
  try {
    const foliage::Scene scene = foliage::readScene(scenePath);
    const std::vector<uint32_t> pixels = render(scene, force2State, validation);
    if (!stbi_write_png(out.c_str(), int(scene.width), int(scene.height), 4, pixels.data(),
                        int(scene.width) * 4)) {
      std::fprintf(stderr, "foliage-ext: cannot write '%s'\n", out.c_str());
      return 1;
    }
    std::printf("image: %s\n", out.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "foliage-ext: %s\n", e.what());
    return 1;
  }
  return 0;
}
