// lavapipe really traces: ray queries through a two-instance scene find the
// hits the geometry says they must.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>

#include "gpu_fixture.h"
#include "kRayQuerySmokeSpv.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/compute.h"

using namespace ommx::vk;

namespace {
struct Ray {
  float origin[4], direction[4];
  uint32_t flags, pad[3];
};
struct Hit {
  uint32_t kind, instance, primitive, candidates;
  float t, u, v;
  uint32_t pad;
};
}  // namespace

TEST_F(GpuTest, RayQueriesFindTheGeometry) {
  // The unit triangle (0,0,0) (1,0,0) (0,1,0): opaque at z = 0 (instance 0),
  // non-opaque lifted to z = 0.5 (instance 1).
  GeometryData opaque, nonOpaque;
  opaque.triangles.vertices = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  opaque.triangles.flags = VK_GEOMETRY_OPAQUE_BIT_KHR;
  nonOpaque.triangles.vertices = opaque.triangles.vertices;
  auto blas0 = buildBottomLevel(ctx(), std::span(&opaque, 1));
  auto blas1 = buildBottomLevel(ctx(), std::span(&nonOpaque, 1));
  ASSERT_TRUE(blas0.ok() && blas1.ok()) << blas0.message() << blas1.message();
  VkAccelerationStructureInstanceKHR inst[2]{};
  inst[0].transform = inst[1].transform = identityTransform();
  inst[1].transform.matrix[2][3] = 0.5f;
  inst[0].mask = inst[1].mask = 0xFF;
  inst[0].accelerationStructureReference = blas0->address();
  inst[1].accelerationStructureReference = blas1->address();
  auto tlas = buildTopLevel(ctx(), inst);
  ASSERT_TRUE(tlas.ok()) << tlas.message();

  constexpr uint32_t kRays = 4096;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> coord(-0.2f, 1.2f);
  std::vector<Ray> rays(kRays);
  for (uint32_t i = 0; i < kRays; ++i) {
    rays[i] = {{coord(rng), coord(rng), 1.0f, 0}, {0, 0, -1, 0}, 0, {}};
    // Every 4th ray skips the non-opaque card with CullNoOpaque.
    if (i % 4 == 3) rays[i].flags = 0x80;
  }
  auto rayBuf = ctx().createBuffer(rays.data(), rays.size() * sizeof(Ray),
                                   VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto hitBuf = ctx().createBuffer(kRays * sizeof(Hit), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  ASSERT_TRUE(rayBuf.ok() && hitBuf.ok());
  ComputeDispatch d;
  d.spirv = kRayQuerySmokeSpv;
  d.bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, tlas->handle()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, hitBuf->handle()}};
  d.pushConstants.resize(4);
  std::memcpy(d.pushConstants.data(), &kRays, 4);
  d.groupCountX = kRays / 64;
  ASSERT_TRUE(runCompute(ctx(), d).ok());

  const Hit* hits = hitBuf->as<Hit>();
  uint32_t inside = 0;
  for (uint32_t i = 0; i < kRays; ++i) {
    const float x = rays[i].origin[0], y = rays[i].origin[1];
    const float margin = 1e-4f;  // stay clear of the edges' watertightness rules
    if (std::fabs(x) < margin || std::fabs(y) < margin || std::fabs(x + y - 1) < margin) continue;
    const bool in = x > 0 && y > 0 && x + y < 1;
    const Hit& h = hits[i];
    if (!in) {
      EXPECT_EQ(h.kind, 0u) << "ray " << i << " at (" << x << ", " << y << ") should miss";
      continue;
    }
    ++inside;
    const bool culled = rays[i].flags == 0x80;
    EXPECT_EQ(h.kind, 1u) << "ray " << i;
    EXPECT_EQ(h.instance, culled ? 0u : 1u) << "ray " << i;
    EXPECT_EQ(h.candidates, culled ? 0u : 1u) << "ray " << i;
    EXPECT_NEAR(h.t, culled ? 1.0f : 0.5f, 1e-5f);
    EXPECT_NEAR(h.u, x, 1e-5f);
    EXPECT_NEAR(h.v, y, 1e-5f);
  }
  EXPECT_GT(inside, kRays / 4);
}
