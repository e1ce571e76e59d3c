// ommx-demo: creates a lavapipe device, builds a small scene (an opaque
// backdrop, a non-opaque "alpha-tested" card and a procedural box), traces one
// ray query per pixel in a compute shader and prints what every ray found.
#include <cstdint>
#include <cstdio>
#include <map>
#include <vector>

#include "kDemoTraceSpv.h"
#include "ommx/vk/acceleration_structure.h"
#include "ommx/vk/compute.h"

using namespace ommx::vk;

namespace {

struct Hit {
  uint32_t kind, instance, primitive;
  float t;
  uint32_t candidates, pad[3];
};

GeometryData quad(float x0, float y0, float x1, float y1, float z, VkGeometryFlagsKHR flags) {
  GeometryData g;
  g.triangles.vertices = {x0, y0, z, x1, y0, z, x0, y1, z, x1, y1, z};
  g.triangles.indices = {0, 1, 2, 1, 3, 2};
  g.triangles.flags = flags;
  return g;
}

int fail(const std::string& what) {
  std::fprintf(stderr, "ommx-demo: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main() {
  auto ctx = Context::create();
  if (!ctx) return fail(ctx.message());
  Context& c = **ctx;
  std::printf("device: %s (%s)\n", c.deviceName().c_str(), c.driverInfo().c_str());

  GeometryData backdrop = quad(-1.8f, -1.8f, 1.8f, 1.8f, 0.0f, VK_GEOMETRY_OPAQUE_BIT_KHR);
  GeometryData card = quad(-1.2f, -0.6f, 0.6f, 1.2f, 0.0f, 0);  // non-opaque: the shader decides
  GeometryData box;
  box.type = GeometryData::Type::kAabbs;
  box.aabbs.aabbs = {{0.7f, -1.4f, 0.0f, 1.5f, -0.4f, 1.0f}};
  auto blasBackdrop = buildBottomLevel(c, std::span(&backdrop, 1));
  auto blasCard = buildBottomLevel(c, std::span(&card, 1));
  auto blasBox = buildBottomLevel(c, std::span(&box, 1));
  if (!blasBackdrop || !blasCard || !blasBox)
    return fail("BLAS build: " + blasBackdrop.message() + blasCard.message() + blasBox.message());

  std::vector<VkAccelerationStructureInstanceKHR> instances(3);
  const AccelerationStructure* blases[3] = {&*blasBackdrop, &*blasCard, &*blasBox};
  for (uint32_t i = 0; i < 3; ++i) {
    instances[i].transform = identityTransform();
    instances[i].mask = 0xFF;
    instances[i].accelerationStructureReference = blases[i]->address();
  }
  instances[1].transform.matrix[2][3] = 2.0f;  // the card floats above the backdrop
  auto tlas = buildTopLevel(c, instances);
  if (!tlas) return fail("TLAS build: " + tlas.message());

  const uint32_t width = 48, height = 24;
  auto hits = c.createBuffer(sizeof(Hit) * width * height, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!hits) return fail(hits.message());
  ComputeDispatch d;
  d.spirv = kDemoTraceSpv;
  d.bindings = {{0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, tlas->handle()},
                {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, hits->handle()}};
  const uint32_t pc[2] = {width, height};
  d.pushConstants.assign(reinterpret_cast<const uint8_t*>(pc), reinterpret_cast<const uint8_t*>(pc + 2));
  d.groupCountX = (width + 7) / 8;
  d.groupCountY = (height + 7) / 8;
  if (auto s = runCompute(c, d); !s) return fail(s.message());

  // Print the picture top row first: '.' miss, '#' backdrop, 'o' card, 'B' box.
  const Hit* h = hits->as<Hit>();
  std::map<char, int> counts;
  uint64_t candidates = 0;
  std::printf("\n");
  for (int y = int(height) - 1; y >= 0; --y) {
    for (uint32_t x = 0; x < width; ++x) {
      const Hit& r = h[y * width + x];
      char ch = r.kind == 0 ? '.' : r.instance == 0 ? '#' : r.instance == 1 ? 'o' : 'B';
      ++counts[ch];
      candidates += r.candidates;
      std::putchar(ch);
    }
    std::putchar('\n');
  }
  std::printf("\n%u rays: %d missed, %d hit the backdrop, %d the card, %d the box; %.2f candidates"
              " returned to the shader per ray\n",
              width * height, counts['.'], counts['#'], counts['o'], counts['B'],
              double(candidates) / (width * height));
  const Hit& centre = h[(height / 2) * width + width / 4];
  std::printf("ray (%u,%u): kind %u instance %u primitive %u t %.3f\n", width / 4, height / 2,
              centre.kind, centre.instance, centre.primitive, centre.t);
  auto messages = c.validationMessages();
  for (const auto& m : messages) std::fprintf(stderr, "validation: %s\n", m.c_str());
  return messages.empty() ? 0 : 1;
}
