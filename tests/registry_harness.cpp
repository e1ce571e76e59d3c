#include "registry_harness.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <sstream>

#include "harness_common.h"
#include "ommx/core/opacity_rules.h"
#include "ommx/micromap_layout.h"
#include "ommx/registry_layout.h"
#include "ommx/table_layout.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/compute.h"

using namespace ommx;
using namespace ommx::test;

bool RegBlas::hasMicromaps() const {
  return std::any_of(geometries.begin(), geometries.end(),
                     [](const RegGeometry& g) { return g.hasMicromap; });
}

namespace {

constexpr uint32_t kSlotCapacity = 8;
constexpr uint32_t kPreparedSlot = 1;
constexpr uint32_t kEmptySlot = 2;  // instance count 0
constexpr uint32_t kPastCapacitySlot = kSlotCapacity + 3;

struct Ray {
  float x, y, z;
  uint32_t flags;
};

// The registry's bytes, with its 64-bit addresses written once the buffer's
// device address is known.
struct RegistryImage {
  std::vector<uint8_t> bytes;
  std::vector<std::pair<size_t, size_t>> addresses;  // (field offset, target offset)

  size_t reserve(size_t size, size_t alignment) {
    const size_t at = (bytes.size() + alignment - 1) / alignment * alignment;
    bytes.resize(at + size, 0);
    return at;
  }
  void u32(size_t at, uint32_t v) { std::memcpy(&bytes[at], &v, 4); }
  void u64(size_t at, uint64_t v) { std::memcpy(&bytes[at], &v, 8); }
  void address(size_t at, size_t target) { addresses.push_back({at, target}); }
};

uint32_t driverCustomIndex(const RegInstance& i) {
  switch (i.slot) {
    case RegSlot::kPrepared:
      return kPreparedSlot;
    case RegSlot::kZero:
      return 0;
    case RegSlot::kPastCapacity:
      return kPastCapacitySlot;
    case RegSlot::kPastCount:
      return kEmptySlot;
  }
  return 0;
}

// SceneTables::driverInstances' rule, the layer's too: the extension's two
// flags mean nothing to the driver, and FORCE_OPAQUE would let it commit
// micro-triangles the micromap drops.
uint32_t driverInstanceFlags(const RegInstance& i, const RegBlas& b) {
  uint32_t f =
      i.flags & ~uint32_t(OMMX_INSTANCE_FORCE_2_STATE | OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS);
  if (b.hasMicromaps()) f &= ~uint32_t(kInstanceForceOpaque);
  return f & 0xFFu;
}

uint32_t word(const std::vector<uint8_t>& image, size_t byte) {
  uint32_t v = 0;
  if (byte + 4 <= image.size()) std::memcpy(&v, &image[byte], 4);
  return v;
}

// docs/lowering.md ("Layer mode"): a micromap is attached to a triangle
// only when every step of the chain is in range and valid; `image` is what
// the registry holds for the geometry's micromap.
bool micromapState(const RegGeometry& g, const RegPoint& p, const std::vector<uint8_t>& image,
                   MicromapState& state) {
  if (p.primitive >= g.recordPrimitiveCount.value_or(g.primitiveCount)) return false;
  uint32_t raw = p.primitive;
  if (g.indexType != kIndexTypeNone) {
    if (g.nullIndexCopy) return false;
    raw = g.indices[p.primitive];
    if (auto s = specialIndexState(raw, g.indexType)) {
      state = *s;
      return true;
    }
  }
  if (!g.micromap) return false;
  const uint64_t triangle = uint64_t(raw) + g.baseTriangle;
  if (word(image, OMMX_MM_W_MAGIC * 4) != OMMX_MM_MAGIC ||
      (word(image, OMMX_MM_W_FLAGS * 4) & OMMX_MM_FLAG_INVALID) ||
      triangle >= word(image, OMMX_MM_W_TRIANGLE_COUNT * 4))
    return false;
  const size_t record = word(image, OMMX_MM_W_RECORDS_OFFSET * 4) + triangle * OMMX_MM_RECORD_BYTES;
  if ((word(image, record + OMMX_MM_R_LEVEL_FORMAT * 4) >> 16) == OMMX_MM_FORMAT_NONE) return false;
  state = g.micromap->stateAt(uint32_t(triangle), p.u, p.v);
  return true;
}

uint32_t resultOf(CandidateOutcome o) {
  return o == CandidateOutcome::kNonOpaque ? 1u : o == CandidateOutcome::kOpaque ? 2u : 0u;
}

}  // namespace

Result<RegBuiltScene> buildRegistryScene(vk::Context& ctx, const RegScene& scene,
                                         bool micromapsEnabled) {
  // Driver BLASes: micromap geometry is built non-opaque.
  std::vector<vk::AccelerationStructure> driverBlases;
  for (const RegBlas& b : scene.blases) {
    std::vector<vk::GeometryData> geometries;
    for (size_t g = 0; g < b.geometries.size(); ++g) {
      const RegGeometry& geometry = b.geometries[g];
      vk::GeometryData d;
      for (uint32_t p = 0; p < geometry.primitiveCount; ++p) {
        const float x = 2.0f * float(p), y = 2.0f * float(g);
        d.triangles.vertices.insert(d.triangles.vertices.end(),
                                    {x, y, 0, x + 1, y, 0, x, y + 1, 0});
        d.aabbs.aabbs.push_back({x, y, -0.1f, x + 1, y + 1, 0.1f});
      }
      // The layer leaves AABB geometry as the application gave it.
      d.type = geometry.aabb ? vk::GeometryData::Type::kAabbs : vk::GeometryData::Type::kTriangles;
      d.triangles.flags = geometry.opaque && !geometry.hasMicromap ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
      d.aabbs.flags = geometry.opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
      geometries.push_back(std::move(d));
    }
    auto built = vk::buildBottomLevel(ctx, geometries);
    if (!built) return built.status();
    driverBlases.push_back(std::move(*built));
  }

  // The registry.
  RegistryImage r;
  const size_t blasCapacity = std::bit_ceil(std::max<size_t>(1, scene.blases.size()));
  r.reserve(OMMX_REG_HEADER_BYTES, 8);
  const size_t slots = r.reserve(kSlotCapacity * OMMX_REG_SLOT_BYTES, 8);
  const size_t entries = r.reserve(blasCapacity * OMMX_REG_BLAS_BYTES, 8);
  r.u32(OMMX_REG_W_MAGIC * 4, OMMX_REG_MAGIC);
  r.u32(OMMX_REG_W_VERSION * 4, OMMX_REG_VERSION);
  r.u32(OMMX_REG_W_SLOT_CAPACITY * 4, kSlotCapacity);
  r.u32(OMMX_REG_W_BLAS_CAPACITY * 4, uint32_t(blasCapacity));
  r.u32(OMMX_REG_W_SLOTS_OFFSET * 4, uint32_t(slots));
  r.u32(OMMX_REG_W_BLAS_OFFSET * 4, uint32_t(entries));
  r.u32(OMMX_REG_W_MAX_PROBE * 4, 1);

  std::map<const RegGeometry*, std::vector<uint8_t>> images;  // what the registry holds
  std::map<const Micromap*, size_t> uncorrupted;              // shared images
  for (size_t b = 0; b < scene.blases.size(); ++b) {
    const RegBlas& blas = scene.blases[b];
    const size_t entry = entries + b * OMMX_REG_BLAS_BYTES;
    const size_t records = r.reserve(blas.geometries.size() * OMMX_REG_GEOMETRY_BYTES, 8);
    r.u64(entry + OMMX_REG_B_KEY, driverBlases[b].address());
    r.address(entry + OMMX_REG_B_GEOMETRIES, records);
    r.u32(entry + OMMX_REG_B_GEOMETRY_COUNT,
          blas.recordGeometryCount.value_or(uint32_t(blas.geometries.size())));
    r.u32(entry + OMMX_REG_B_FLAGS, blas.hasMicromaps() ? OMMX_REG_BLAS_HAS_MICROMAPS : 0u);
    for (size_t g = 0; g < blas.geometries.size(); ++g) {
      const RegGeometry& geometry = blas.geometries[g];
      const size_t record = records + g * OMMX_REG_GEOMETRY_BYTES;
      const uint32_t code = geometry.hasMicromap ? indexTypeCode(geometry.indexType) : 0u;
      r.u32(record + OMMX_REG_G_FLAGS,
            (geometry.opaque ? OMMX_GEOMETRY_OPAQUE : 0u) |
                (geometry.aabb ? OMMX_GEOMETRY_IS_AABBS : 0u) |
                (geometry.hasMicromap ? OMMX_GEOMETRY_HAS_MICROMAP : 0u) |
                code << OMMX_GEOMETRY_INDEX_SHIFT);
      r.u32(record + OMMX_REG_G_BASE_TRIANGLE, geometry.baseTriangle);
      r.u32(record + OMMX_REG_G_PRIMITIVE_COUNT,
            geometry.recordPrimitiveCount.value_or(geometry.primitiveCount));
      if (!geometry.hasMicromap) continue;
      if (code != OMMX_INDEX_CODE_NONE && !geometry.nullIndexCopy) {
        const size_t indices = r.reserve(geometry.primitiveCount * 4, 8);
        for (uint32_t p = 0; p < geometry.primitiveCount; ++p)
          r.u32(indices + p * 4, geometry.indices[p]);
        r.address(record + OMMX_REG_G_INDICES, indices);
      }
      if (!geometry.micromap) continue;
      std::vector<uint8_t> image = geometry.micromap->deviceImage();
      if (geometry.corruptImage) geometry.corruptImage(image);
      size_t at;
      auto shared = uncorrupted.find(geometry.micromap);
      if (!geometry.corruptImage && shared != uncorrupted.end()) {
        at = shared->second;
      } else {
        at = r.reserve(image.size(), 256);
        std::memcpy(&r.bytes[at], image.data(), image.size());
        if (!geometry.corruptImage) uncorrupted[geometry.micromap] = at;
      }
      r.address(record + OMMX_REG_G_MICROMAP, at);
      images[&geometry] = std::move(image);
    }
  }
  const size_t instanceRecords = r.reserve(scene.instances.size() * OMMX_REG_INSTANCE_BYTES, 8);
  for (size_t i = 0; i < scene.instances.size(); ++i) {
    const RegInstance& inst = scene.instances[i];
    const RegBlas& blas = scene.blases[inst.blas];
    const size_t record = instanceRecords + i * OMMX_REG_INSTANCE_BYTES;
    r.u32(record + OMMX_REG_I_CUSTOM_INDEX_FLAGS,
          (inst.customIndex & 0xFFFFFFu) | (inst.flags & 0xFFu) << 24);
    r.u32(record + OMMX_REG_I_LAYER_FLAGS,
          blas.hasMicromaps() ? OMMX_REG_INSTANCE_HAS_MICROMAPS : 0u);
    if (!blas.nullEntry)
      r.address(record + OMMX_REG_I_BLAS, entries + inst.blas * OMMX_REG_BLAS_BYTES);
  }
  r.address(slots + kPreparedSlot * OMMX_REG_SLOT_BYTES + OMMX_REG_S_INSTANCES, instanceRecords);
  r.u32(slots + kPreparedSlot * OMMX_REG_SLOT_BYTES + OMMX_REG_S_INSTANCE_COUNT,
        uint32_t(scene.instances.size()));
  r.address(slots + kEmptySlot * OMMX_REG_SLOT_BYTES + OMMX_REG_S_INSTANCES, instanceRecords);
  r.reserve(0, 256);

  // The registry starts 256-aligned inside its buffer, as images must.
  auto registryBuf = ctx.createBuffer(r.bytes.size() + 256, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!registryBuf) return registryBuf.status();
  const uint64_t shift = (256 - registryBuf->address() % 256) % 256;
  const uint64_t base = registryBuf->address() + shift;
  for (auto [field, target] : r.addresses) r.u64(field, base + target);
  std::memcpy(registryBuf->as<uint8_t>() + shift, r.bytes.data(), r.bytes.size());

  // The TLAS as the layer hands it to the driver.
  std::vector<VkAccelerationStructureInstanceKHR> instances;
  for (size_t i = 0; i < scene.instances.size(); ++i) {
    const RegInstance& inst = scene.instances[i];
    VkAccelerationStructureInstanceKHR d = sceneInstance(
        i, driverInstanceFlags(inst, scene.blases[inst.blas]), driverBlases[inst.blas].address());
    d.instanceCustomIndex = driverCustomIndex(inst);
    d.instanceShaderBindingTableRecordOffset =
        !scene.blases[inst.blas].geometries.empty() && scene.blases[inst.blas].geometries[0].aabb;
    instances.push_back(d);
  }
  auto tlas = vk::buildTopLevel(ctx, instances);
  if (!tlas) return tlas.status();

  // What each point must give.
  RegBuiltScene built;
  for (const RegPoint& p : scene.points) {
    const RegInstance& inst = scene.instances[p.instance];
    const RegBlas& blas = scene.blases[inst.blas];
    const RegGeometry& g = blas.geometries[p.geometry];
    RegBuiltScene::Expect e;
    e.aabb = g.aabb;
    e.found = inst.slot == RegSlot::kPrepared;
    e.described = e.found && !blas.nullEntry &&
                  p.geometry < blas.recordGeometryCount.value_or(blas.geometries.size());
    const bool lookup = e.found && blas.hasMicromaps() && !blas.nullEntry &&
                        p.geometry < blas.recordGeometryCount.value_or(blas.geometries.size());
    if (lookup) {
      e.opacity.geometryOpaque = g.opaque;
      e.instanceFlags = inst.flags;
      if (micromapsEnabled && g.hasMicromap) {
        auto image = images.find(&g);
        e.opacity.micromapAttached = micromapState(
            g, p, image == images.end() ? std::vector<uint8_t>{} : image->second, e.opacity.state);
      }
    } else {
      // The driver's view: the flags it was given.
      e.opacity.geometryOpaque = g.opaque && !g.hasMicromap;
      e.instanceFlags = driverInstanceFlags(inst, blas);
    }
    e.customIndex = e.found ? inst.customIndex : driverCustomIndex(inst);
    built.points.push_back(e);
  }
  built.registry = std::move(*registryBuf);
  built.address = base;
  built.blases = std::move(driverBlases);
  built.tlas = std::move(*tlas);
  return built;
}

CandidateOutcome RegBuiltScene::outcome(size_t point, uint32_t rayFlags) const {
  const Expect& e = points[point];
  if (e.aabb) return classifyAabbCandidate(e.opacity.geometryOpaque, e.instanceFlags, rayFlags);
  return classifyTriangleCandidate(e.opacity, e.instanceFlags, rayFlags);
}

RegReport runRegistryScene(vk::Context& ctx, const RegScene& scene,
                           const std::vector<uint32_t>& rayFlags,
                           const std::function<std::vector<uint32_t>(uint64_t)>& lowerFor,
                           uint32_t wordsPerRay, bool micromapsEnabled, uint32_t timedDispatches) {
  RegReport report;
  auto fail = [&](const std::string& e) {
    report.error = e;
    return report;
  };

  auto builtScene = buildRegistryScene(ctx, scene, micromapsEnabled);
  if (!builtScene) return fail(builtScene.message());
  const uint64_t base = builtScene->address;
  const vk::AccelerationStructure* tlas = &*builtScene->tlas;

  // Rays and what each must give.
  std::vector<Ray> rays;
  std::vector<std::array<uint32_t, 2>> expected;
  std::vector<const RegPoint*> pointOf;
  for (size_t i = 0; i < scene.points.size(); ++i) {
    const RegPoint& p = scene.points[i];
    const RegBuiltScene::Expect& e = builtScene->points[i];
    for (uint32_t flags : rayFlags) {
      rays.push_back({2.0f * float(p.primitive) + p.u, 2.0f * float(p.geometry) + p.v,
                      4.0f * float(p.instance) + 1.0f, flags});
      const uint32_t outcome = resultOf(builtScene->outcome(i, flags));
      const uint32_t customIndex = outcome == 0 ? ~0u : e.customIndex;
      if (outcome != 0 && e.found) ++report.appCustomIndices;
      expected.push_back({outcome, customIndex});
      pointOf.push_back(&p);
    }
  }
  report.rays = rays.size();

  const std::vector<uint32_t> lowered = lowerFor(base);
  if (lowered.empty()) return fail("the lowering failed");
  auto rayBuf =
      ctx.createBuffer(rays.data(), rays.size() * sizeof(Ray), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto resultBuf =
      ctx.createBuffer(rays.size() * 4 * wordsPerRay, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !resultBuf) return fail("buffer allocation failed");
  std::memset(resultBuf->data(), 0xEE, rays.size() * 4 * wordsPerRay);
  vk::ComputeDispatch d;
  d.spirv = lowered;
  d.bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, tlas->handle()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, resultBuf->handle()}};
  if (Status s = dispatchPerRay(ctx, d, uint32_t(rays.size()), timedDispatches, &report.dispatchMs);
      !s)
    return fail(s.message());

  const uint32_t* got = resultBuf->as<uint32_t>();
  for (size_t i = 0; i < rays.size(); ++i) {
    ++report.perOutcome[expected[i][0]];
    const bool outcomeOk = got[i * wordsPerRay] == expected[i][0];
    const bool indexOk = wordsPerRay < 2 || got[i * 2 + 1] == expected[i][1];
    if (outcomeOk && indexOk) continue;
    ++report.mismatches;
    if (report.firstMismatches.size() >= 10) continue;
    const RegPoint& p = *pointOf[i];
    std::ostringstream s;
    s << "instance " << p.instance << " (flags 0x" << std::hex << scene.instances[p.instance].flags
      << ") geometry " << std::dec << p.geometry << " primitive " << p.primitive << " point ("
      << p.u << ", " << p.v << ") ray flags 0x" << std::hex << rays[i].flags << ": got " << std::dec
      << got[i * wordsPerRay];
    if (wordsPerRay == 2) s << " / custom index " << got[i * 2 + 1];
    s << ", expected " << expected[i][0];
    if (wordsPerRay == 2) s << " / custom index " << expected[i][1];
    report.firstMismatches.push_back(s.str());
  }
  return report;
}
