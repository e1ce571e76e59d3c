#include "omm_harness.h"

#include <algorithm>
#include <cstring>
#include <sstream>

#include "harness_common.h"
#include "ommx/core/bird_curve.h"
#include "ommx/core/opacity_rules.h"
#include "ommx/vkutil/acceleration_structure.h"

using namespace ommx;
using namespace ommx::test;

std::vector<std::array<float, 2>> microTriangleCentroids(uint32_t level, uint32_t limit) {
  const uint64_t count = microTriangleCount(level);
  const uint64_t n = std::min<uint64_t>(count, limit);
  std::vector<std::array<float, 2>> out;
  out.reserve(n);
  for (uint64_t k = 0; k < n; ++k) {
    const uint32_t index = uint32_t(k * count / n);
    const auto v = microTriangleVertices(index, level);
    out.push_back({float((v[0].u + v[1].u + v[2].u) / 3), float((v[0].v + v[1].v + v[2].v) / 3)});
  }
  return out;
}

namespace {

struct Ray {
  float u, v, z;
  uint32_t flags;
};

// What omm_shape.comp writes for the outcome a conforming implementation
// gives this target, point and flags.
uint32_t expectedResult(const OmmTarget& t, std::array<float, 2> p, uint32_t rayFlags,
                        bool enabled) {
  switch (expectedOutcome(t, p, rayFlags, enabled)) {
    case CandidateOutcome::kNonOpaque:
      return 1;
    case CandidateOutcome::kOpaque:
      return 2;
    default:
      return 0;
  }
}

}  // namespace

CandidateOutcome expectedOutcome(const OmmTarget& t, std::array<float, 2> p, uint32_t rayFlags,
                                 bool enabled) {
  const bool opaque = t.geometry.flags & VK_GEOMETRY_OPAQUE_BIT_KHR;
  if (t.geometry.type == GeometryDesc::Type::kAabbs)
    return classifyAabbCandidate(opaque, t.instanceFlags, rayFlags);
  TriangleOpacity op;
  op.geometryOpaque = opaque;
  if (t.geometry.opacityMicromap && enabled) {
    const TrianglesOpacityMicromap& b = *t.geometry.opacityMicromap;
    const uint32_t raw = readMicromapIndex(b.indexData, b.indexStride, b.indexType, 0);
    op.micromapAttached = true;
    if (auto s = specialIndexState(raw, b.indexType))
      op.state = *s;
    else
      op.state = b.micromap->stateAt(raw + b.baseTriangle, p[0], p[1]);
  }
  return classifyTriangleCandidate(op, t.instanceFlags, rayFlags);
}

OmmReport runOmmShape(vk::Context& ctx, std::span<const uint32_t> lowered,
                      const std::vector<OmmTarget>& targets, const OmmRun& run,
                      std::vector<uint32_t>* raw) {
  OmmReport report;
  auto fail = [&](const std::string& e) {
    report.error = e;
    return report;
  };

  // One BLAS and one instance per target, instance k lifted to z = 4k.
  std::vector<EmulatedBlas> blases;
  blases.reserve(targets.size());
  std::vector<vk::AccelerationStructure> driverBlases;
  std::vector<VkAccelerationStructureInstanceKHR> instances;
  for (size_t k = 0; k < targets.size(); ++k) {
    auto blas = EmulatedBlas::create(std::span(&targets[k].geometry, 1), targets[k].buildFlags);
    if (!blas) return fail("target " + std::to_string(k) + ": " + blas.message());
    blases.push_back(std::move(*blas));
    vk::GeometryData g;
    g.triangles.vertices = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    g.triangles.flags = blases.back().driverGeometryFlags(0);
    auto built = vk::buildBottomLevel(ctx, std::span(&g, 1));
    if (!built) return fail(built.message());
    instances.push_back(sceneInstance(k, targets[k].instanceFlags, built->address()));
    driverBlases.push_back(std::move(*built));
  }
  auto built = buildTableScene(ctx, instances, blases);
  if (!built) return fail(built.message());
  const SceneTables& tables = built->tables;

  std::vector<Ray> rays;
  std::vector<uint32_t> expected;
  for (size_t k = 0; k < targets.size(); ++k)
    for (const auto& p : targets[k].points)
      for (uint32_t flags : run.rayFlags) {
        rays.push_back({p[0], p[1], 4.0f * float(k) + 1.0f, flags});
        expected.push_back(expectedResult(targets[k], p, flags, run.micromapsEnabled));
      }
  report.rays = rays.size();
  auto rayBuf =
      ctx.createBuffer(rays.data(), rays.size() * sizeof(Ray), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto resultBuf = ctx.createBuffer(rays.size() * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto tableBuf = ctx.createBuffer(tables.words().data(), tables.sizeBytes(),
                                   VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !resultBuf || !tableBuf) return fail("buffer allocation failed");
  std::memset(resultBuf->data(), 0xEE, rays.size() * 4);

  vk::ComputeDispatch d;
  d.spirv = lowered;
  d.bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, built->tlas.handle()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, resultBuf->handle()},
      {1, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, tableBuf->handle()}};
  d.specialization = run.specialization;
  if (Status s =
          dispatchPerRay(ctx, d, uint32_t(rays.size()), run.timedDispatches, &report.dispatchMs);
      !s)
    return fail(s.message());

  const uint32_t* got = resultBuf->as<uint32_t>();
  if (raw) {
    raw->assign(got, got + rays.size());
    return report;
  }
  size_t ray = 0;
  for (size_t k = 0; k < targets.size(); ++k)
    for (const auto& p : targets[k].points)
      for (uint32_t flags : run.rayFlags) {
        ++report.perOutcome[expected[ray]];
        if (got[ray] != expected[ray]) {
          ++report.mismatches;
          if (report.firstMismatches.size() < 10) {
            std::ostringstream s;
            s << "target " << k << " (instance flags 0x" << std::hex << targets[k].instanceFlags
              << ", geometry flags 0x" << targets[k].geometry.flags << ") point (" << p[0] << ", "
              << p[1] << ") ray flags 0x" << flags << ": got 0x" << got[ray] << ", expected "
              << expected[ray];
            report.firstMismatches.push_back(s.str());
          }
        }
        ++ray;
      }
  return report;
}
