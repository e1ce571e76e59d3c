#include "ommx/trace/device_scene.h"

#include <algorithm>
#include <cstring>

#include "ommx/passes/lower_ray_queries.h"
#include "ommx/trace/trace_io.h"

namespace ommx::vk {

Result<DeviceScene> DeviceScene::build(Context& ctx, const Scene& scene) {
  if (Status s = validateScene(scene); !s) return s;
  DeviceScene d;
  d.emulated_.reserve(scene.blases.size());
  for (size_t b = 0; b < scene.blases.size(); ++b) {
    const SceneBlas& sb = scene.blases[b];
    std::vector<GeometryDesc> descs;
    std::vector<GeometryData> driver;
    for (const SceneGeometry& g : sb.geometries) {
      descs.push_back(trace_io::geometryDesc(scene, g, d.indexStorage_));
      GeometryData data;
      if (g.aabbs) {
        data.type = GeometryData::Type::kAabbs;
        for (const auto& box : g.boxes)
          data.aabbs.aabbs.push_back({box[0], box[1], box[2], box[3], box[4], box[5]});
      } else {
        for (const auto& v : g.vertices)
          data.triangles.vertices.insert(data.triangles.vertices.end(), v.begin(), v.end());
        data.triangles.indices = g.indices;
      }
      driver.push_back(std::move(data));
    }
    auto emulated = EmulatedBlas::create(descs, sb.buildFlags, {sb.partitionOpaqueTriangles});
    if (!emulated) return Status::error("blases[" + std::to_string(b) + "]." + emulated.message());
    d.emulated_.push_back(std::move(*emulated));
    std::vector<GeometryData> perDriver;
    for (const DriverGeometry& dg : d.emulated_.back().driverGeometries()) {
      GeometryData data;
      if (dg.kind == DriverGeometry::Kind::kPlain) {
        data = driver[dg.appGeometry];
      } else {
        auto vertices = dg.gatherVertices(driver[dg.appGeometry].triangles.vertices);
        if (!vertices)
          return Status::error("blases[" + std::to_string(b) + "]: " + vertices.message());
        data.triangles.vertices = std::move(*vertices);
      }
      (data.type == GeometryData::Type::kAabbs ? data.aabbs.flags : data.triangles.flags) =
          dg.flags;
      perDriver.push_back(std::move(data));
    }
    driver = std::move(perDriver);
    auto built = buildBottomLevel(ctx, driver);
    if (!built) return Status::error("blases[" + std::to_string(b) + "]: " + built.message());
    d.blases_.push_back(std::move(*built));
  }

  std::vector<VkAccelerationStructureInstanceKHR> instances;
  std::vector<const EmulatedBlas*> blasOf;
  for (size_t i = 0; i < scene.instances.size(); ++i) {
    const SceneInstance& si = scene.instances[i];
    VkAccelerationStructureInstanceKHR inst =
        trace_io::driverInstance(si, d.blases_[si.blas].address());
    inst.instanceShaderBindingTableRecordOffset = trace_io::pipelineHitRecordOffset(scene, si);
    instances.push_back(inst);
    blasOf.push_back(&d.emulated_[si.blas]);
  }
  auto tables = SceneTables::build(instances, blasOf);
  if (!tables) return tables.status();
  d.tables_ = std::move(*tables);
  auto tlas = buildTopLevel(ctx, d.tables_.driverInstances());
  if (!tlas) return tlas.status();
  d.tlas_ = std::move(*tlas);
  if (VkResult r = d.tableBuffer_.upload(ctx.physicalDevice(), ctx.device(), d.tables_);
      r != VK_SUCCESS)
    return Status::error("TableBuffer::upload failed: " + resultName(r));
  const trace_io::AabbTables aabb = trace_io::aabbTables(scene);
  auto ai = ctx.createBuffer(aabb.index.data(), aabb.index.size() * 4,
                             VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto ab = ctx.createBuffer(aabb.boxes.data(), aabb.boxes.size() * 4,
                             VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!ai || !ab) return Status::error("buffer allocation failed");
  d.aabbIndex_ = std::move(*ai);
  d.aabbs_ = std::move(*ab);
  return d;
}

using trace_io::GpuCandidate;
using trace_io::GpuRay;
using trace_io::GpuResult;

Result<std::vector<RayTrace>> traceOnDevice(Context& ctx, const Scene& scene,
                                            std::span<const uint32_t> shader,
                                            uint32_t maxCandidates) {
  if (shader.empty()) shader = trace_io::defaultShader(scene);
  LoweringOptions options;
  options.backend = ommx::TableBackend{1, 0};
  auto lowered = lowerOpacityMicromaps(shader, options);
  if (!lowered) return lowered.status();
  auto built = DeviceScene::build(ctx, scene);
  if (!built) return built.status();

  const uint32_t n = uint32_t(scene.rays.size());
  const std::vector<GpuRay> rays = trace_io::gpuRays(scene);
  auto rayBuf = ctx.createBuffer(rays.data(), rays.size() * sizeof(GpuRay),
                                 VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto resBuf = ctx.createBuffer(size_t(n) * sizeof(GpuResult), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto candBuf = ctx.createBuffer(size_t(n) * maxCandidates * sizeof(GpuCandidate),
                                  VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !resBuf || !candBuf) return Status::error("buffer allocation failed");
  ComputeDispatch d;
  d.spirv = lowered->spirv;
  d.bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, built->tlas()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, resBuf->handle()},
      {0, 3, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, candBuf->handle()},
      {0, 4, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->aabbIndex().handle()},
      {0, 5, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->aabbs().handle()},
      {1, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, built->tableBuffer().buffer()}};
  if (scene.khr) d.specialization = {{0, scene.enableOpacityMicromap ? 1u : 0u}};
  const uint32_t pc[2] = {n, maxCandidates};
  d.pushConstants.resize(8);
  std::memcpy(d.pushConstants.data(), pc, 8);
  const trace_io::Groups groups = trace_io::groupsFor(n);
  d.groupCountX = groups.x;
  d.groupCountY = groups.y;
  if (n)
    if (Status s = runCompute(ctx, d); !s) return s;

  return trace_io::readTraces(resBuf->as<GpuResult>(), candBuf->as<GpuCandidate>(), n,
                              maxCandidates);
}

}  // namespace ommx::vk
