#include "library_frame.h"

#include <chrono>
#include <cstring>
#include <stdexcept>

#include "ommx/passes/lower_ray_queries.h"
#include "ommx/runtime/scene_tables.h"
#include "ommx/runtime/table_buffer.h"
#include "ommx/trace/trace_io.h"
#include "rawvk/acceleration.h"
#include "rawvk/compute.h"

namespace ommx::bench {
namespace {

double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::runtime_error failure(const std::string& what, const Status& s) {
  return std::runtime_error("library frame: " + what + ": " + s.message());
}

}  // namespace

struct LibraryFrame::Impl {
  rawvk::Device& device;
  std::vector<std::vector<uint8_t>> indexStorage;  // micromap indices the tables read on the host
  std::vector<EmulatedBlas> emulated;
  std::unique_ptr<rawvk::SceneBuilder> builder;
  std::unique_ptr<rawvk::TopLevel> tlas;
  SceneTables tables;
  vk::TableBuffer tableBuffer;
  std::unique_ptr<rawvk::ComputeProgram> program;
  rawvk::Buffer *results = nullptr, *candidates = nullptr;
  uint32_t rays = 0, maxCandidates = 0;
};

LibraryFrame::LibraryFrame(rawvk::Device& device, const Scene& scene,
                           std::span<const uint32_t> shader, uint32_t maxCandidates)
    : impl_(new Impl{device}) {
  Impl& d = *impl_;
  if (Status s = validateScene(scene); !s) throw failure("the scene", s);
  LoweringOptions lo;
  lo.backend = ommx::TableBackend{0, kTableBinding};
  const auto t0 = std::chrono::steady_clock::now();
  auto lowered = lowerOpacityMicromaps(shader, lo);
  loweringSeconds = since(t0);
  if (!lowered) throw failure("lowering", lowered.status());
  loweredSpirv = lowered->spirv;

  d.builder = std::make_unique<rawvk::SceneBuilder>(device);
  d.emulated.reserve(scene.blases.size());
  std::vector<uint32_t> blasIds;
  for (const SceneBlas& sb : scene.blases) {
    std::vector<GeometryDesc> descs;
    for (const SceneGeometry& g : sb.geometries) {
      descs.push_back(trace_io::geometryDesc(scene, g, d.indexStorage));
    }
    auto e = EmulatedBlas::create(descs, sb.buildFlags, {sb.partitionOpaqueTriangles});
    if (!e) throw failure("EmulatedBlas::create", e.status());
    d.emulated.push_back(std::move(*e));
    // The driver's geometry: each plain geometry as the scene has it, each
    // partition from its gathered vertices; the flags the tables decided.
    std::vector<rawvk::GeometryDesc> driver;
    for (const DriverGeometry& dg : d.emulated.back().driverGeometries()) {
      const SceneGeometry& g = sb.geometries[dg.appGeometry];
      rawvk::GeometryDesc r;
      r.aabbs = g.aabbs;
      r.flags = dg.flags;
      std::vector<float> vertices;
      for (const auto& v : g.vertices) vertices.insert(vertices.end(), v.begin(), v.end());
      if (dg.kind == DriverGeometry::Kind::kPlain) {
        r.vertices = std::move(vertices);
        r.indices = g.indices;
        for (const auto& box : g.boxes)
          r.boxes.push_back({box[0], box[1], box[2], box[3], box[4], box[5]});
      } else {
        auto gathered = dg.gatherVertices(vertices);
        if (!gathered) throw failure("gatherVertices", gathered.status());
        r.vertices = std::move(*gathered);
      }
      driver.push_back(std::move(r));
    }
    // The driver knows none of the extension's build flags (0x40 and up).
    blasIds.push_back(d.builder->addBlas(std::move(driver), sb.buildFlags & 0x3Fu));
  }
  std::vector<VkAccelerationStructureInstanceKHR> instances;
  std::vector<const EmulatedBlas*> blasOf;
  for (const SceneInstance& si : scene.instances) {
    instances.push_back(trace_io::driverInstance(si, d.builder->blasAddress(blasIds[si.blas])));
    blasOf.push_back(&d.emulated[si.blas]);
  }
  auto tables = SceneTables::build(instances, blasOf);
  if (!tables) throw failure("SceneTables::build", tables.status());
  d.tables = std::move(*tables);
  d.tlas = std::make_unique<rawvk::TopLevel>(device, d.tables.driverInstances());
  VkCommandBuffer cb = device.begin();
  d.builder->record(cb);
  d.tlas->record(cb);
  device.submitAndWait(cb);
  rawvk::check(d.tableBuffer.upload(device.physical, device.device, d.tables),
               "TableBuffer::upload");

  d.rays = uint32_t(scene.rays.size());
  d.maxCandidates = maxCandidates;
  const auto gpuRays = trace_io::gpuRays(scene);
  const auto aabb = trace_io::aabbTables(scene);
  constexpr VkBufferUsageFlags kStorage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
  rawvk::Buffer* rayBuf =
      device.buffer(gpuRays.size() * sizeof(trace_io::GpuRay), kStorage, "rays", gpuRays.data());
  d.results = device.buffer(size_t(d.rays) * sizeof(trace_io::GpuResult), kStorage, "results");
  d.candidates = device.buffer(size_t(d.rays) * maxCandidates * sizeof(trace_io::GpuCandidate),
                               kStorage, "candidates");
  rawvk::Buffer* aabbIndex =
      device.buffer(aabb.index.size() * 4, kStorage, "AABB index", aabb.index.data());
  rawvk::Buffer* boxes = device.buffer(aabb.boxes.size() * 4, kStorage, "AABBs", aabb.boxes.data());
  const VkDescriptorType kBuffer = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  std::vector<rawvk::Binding> bindings = {
      {0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, d.tlas->handle()},
      {1, kBuffer, rayBuf->buffer},
      {2, kBuffer, d.results->buffer},
      {3, kBuffer, d.candidates->buffer},
      {4, kBuffer, aabbIndex->buffer},
      {5, kBuffer, boxes->buffer},
      {kTableBinding, kBuffer, d.tableBuffer.buffer()}};
  std::vector<std::pair<uint32_t, uint32_t>> specialization;
  if (scene.khr) specialization.push_back({0, scene.enableOpacityMicromap ? 1u : 0u});
  d.program =
      std::make_unique<rawvk::ComputeProgram>(device, loweredSpirv, bindings, 8, specialization);
  moduleSeconds = d.program->moduleSeconds;
  pipelineSeconds = d.program->pipelineSeconds;
}

LibraryFrame::~LibraryFrame() = default;

std::vector<RayTrace> LibraryFrame::trace(double* seconds) {
  Impl& d = *impl_;
  VkCommandBuffer cb = d.device.begin();
  const uint32_t pc[2] = {d.rays, d.maxCandidates};
  const trace_io::Groups groups = trace_io::groupsFor(d.rays);
  d.program->record(cb, pc, groups.x, groups.y);
  rawvk::memoryBarrier(cb, VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT,
                       VK_ACCESS_2_SHADER_STORAGE_WRITE_BIT, VK_PIPELINE_STAGE_2_HOST_BIT,
                       VK_ACCESS_2_HOST_READ_BIT);
  const auto t0 = std::chrono::steady_clock::now();
  d.device.submitAndWait(cb);
  if (seconds) *seconds = since(t0);
  auto traces =
      trace_io::readTraces(d.results->as<trace_io::GpuResult>(),
                           d.candidates->as<trace_io::GpuCandidate>(), d.rays, d.maxCandidates);
  if (!traces) throw failure("reading the results", traces.status());
  return std::move(*traces);
}

}  // namespace ommx::bench
