#include "ommx/trace/layer_trace.h"

#include <chrono>
#include <cstring>

#include "ommx/trace/trace_io.h"
#include "rawvk/acceleration.h"
#include "rawvk/compute.h"
#include "rawvk/device.h"
#include "rawvk/tracing.h"

namespace ommx {
namespace {

// VK_BUILD_ACCELERATION_STRUCTURE_MICROMAP_LOSSY_BIT_KHR: no EXT meaning.
constexpr VkBuildAccelerationStructureFlagsKHR kKhrLossyBit = 0x400;
// VK_INDEX_TYPE_UINT8 as the scene format stores it (KHR only for micromaps).
constexpr VkIndexType kIndexTypeUint8 = VkIndexType(1000265000);

uint32_t indexSize(VkIndexType t) {
  return t == VK_INDEX_TYPE_UINT16   ? 2
         : t == VK_INDEX_TYPE_UINT32 ? 4
         : t == kIndexTypeUint8      ? 1
                                     : 0;
}

// The extension's binding of one geometry, and the histogram of what it
// references (the size-query input the extension asks for).
rawvk::MicromapBinding bindingOf(const Scene& scene, const SceneMicromapBinding& m,
                                 uint32_t primitives) {
  rawvk::MicromapBinding b;
  VkIndexType type = VkIndexType(m.indexType);
  const bool widen = type == kIndexTypeUint8;
  if (widen) type = VK_INDEX_TYPE_UINT16;
  b.indexType = type;
  b.baseTriangle = m.baseTriangle;
  b.micromap = m.micromap;
  const uint32_t size = indexSize(type);
  b.indexStride = size;
  const Micromap* micromap = m.micromap < 0 ? nullptr : &scene.micromaps[size_t(m.micromap)];
  std::vector<std::pair<uint32_t, uint32_t>> used;  // (level, format) per referencing triangle
  for (uint32_t p = 0; p < primitives; ++p) {
    uint64_t index = p;  // NONE: the primitive's own index
    bool special = false;
    if (size) {
      const int64_t v = p < m.indices.size() ? m.indices[p] : 0;
      uint32_t raw = uint32_t(uint64_t(v));  // -1..-4 become their unsigned casts
      if (widen && v >= 0xFC && v <= 0xFF) raw = 0xFF00u | uint32_t(v);  // UINT8's special patterns
      const uint32_t patternBase = size == 2 ? 0xFFFCu : 0xFFFFFFFCu;
      raw &= size == 2 ? 0xFFFFu : 0xFFFFFFFFu;
      special = raw >= patternBase;
      index = raw;
      const size_t at = b.indices.size();
      b.indices.resize(at + size);
      std::memcpy(b.indices.data() + at, &raw, size);
    }
    if (special || !micromap) continue;
    const uint64_t t = index + m.baseTriangle;
    if (t >= micromap->triangleCount()) continue;  // validateScene refused it already
    const auto& rec = micromap->triangles()[size_t(t)];
    used.emplace_back(rec.subdivisionLevel, rec.format);
  }
  for (const auto& [level, format] : used) {
    bool found = false;
    for (VkMicromapUsageEXT& u : b.usage)
      if (u.subdivisionLevel == level && u.format == format) ++u.count, found = true;
    if (!found) b.usage.push_back({1, level, format});
  }
  return b;
}

}  // namespace

struct LayerTrace::Impl {
  // Declared first so that it is destroyed last.
  std::unique_ptr<rawvk::Device> device;
  std::unique_ptr<rawvk::SceneBuilder> builder;
  std::unique_ptr<rawvk::TopLevel> tlas;
  std::unique_ptr<rawvk::ComputeProgram> program;  // or, with --pipeline:
  std::unique_ptr<rawvk::TracingProgram> tracing;
  rawvk::Buffer *results = nullptr, *candidates = nullptr;
  uint32_t rays = 0, maxCandidates = 0;
  double lastDispatch = 0;

  void build(const Scene& scene, std::span<const uint32_t> shader, const LayerTraceOptions& o);
};

void LayerTrace::Impl::build(const Scene& scene, std::span<const uint32_t> shader,
                             const LayerTraceOptions& o) {
  rawvk::DeviceOptions dopt;
  dopt.ommxLayer = true;
  dopt.validation = o.validation;
  dopt.rayTracingPipeline = o.pipeline;
  device = std::make_unique<rawvk::Device>(dopt);
  rawvk::Device& dev = *device;
  builder = std::make_unique<rawvk::SceneBuilder>(dev);
  for (const Micromap& m : scene.micromaps) {
    rawvk::MicromapDesc d;
    for (const auto& u : m.usageCounts())
      d.usage.push_back({u.count, u.subdivisionLevel, u.format});
    for (const auto& t : m.triangles())
      d.triangles.push_back({t.dataOffset, t.subdivisionLevel, t.format});
    d.data.assign(m.data().begin(), m.data().end());
    builder->addMicromap(d);
  }
  for (const SceneBlas& sb : scene.blases) {
    std::vector<rawvk::GeometryDesc> geometries;
    for (const SceneGeometry& g : sb.geometries) {
      rawvk::GeometryDesc d;
      d.aabbs = g.aabbs;
      d.flags = g.opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
      for (const auto& box : g.boxes)
        d.boxes.push_back({box[0], box[1], box[2], box[3], box[4], box[5]});
      for (const auto& v : g.vertices) d.vertices.insert(d.vertices.end(), v.begin(), v.end());
      d.indices = g.indices;
      if (g.opacityMicromap) d.micromap = bindingOf(scene, *g.opacityMicromap, g.primitiveCount());
      geometries.push_back(std::move(d));
    }
    builder->addBlas(std::move(geometries), sb.buildFlags & ~kKhrLossyBit);
  }
  std::vector<VkAccelerationStructureInstanceKHR> instances;
  for (const SceneInstance& si : scene.instances) {
    // The flags 0x10 / 0x20 as the application gives them: the layer maps them.
    VkAccelerationStructureInstanceKHR inst =
        trace_io::driverInstance(si, builder->blasAddress(si.blas));
    inst.instanceShaderBindingTableRecordOffset = trace_io::pipelineHitRecordOffset(scene, si);
    instances.push_back(inst);
  }
  tlas = std::make_unique<rawvk::TopLevel>(dev, instances);
  VkCommandBuffer cb = dev.begin();
  builder->record(cb);
  tlas->record(cb);
  dev.submitAndWait(cb);

  rays = uint32_t(scene.rays.size());
  maxCandidates = o.maxCandidates;
  const std::vector<trace_io::GpuRay> gpuRays = trace_io::gpuRays(scene);
  const trace_io::AabbTables aabb = trace_io::aabbTables(scene);
  constexpr VkBufferUsageFlags kStorage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
  rawvk::Buffer* rayBuf =
      dev.buffer(gpuRays.size() * sizeof(trace_io::GpuRay), kStorage, "rays", gpuRays.data());
  results = dev.buffer(size_t(rays) * sizeof(trace_io::GpuResult), kStorage, "results");
  candidates = dev.buffer(size_t(rays) * maxCandidates * sizeof(trace_io::GpuCandidate), kStorage,
                          "candidates");
  rawvk::Buffer* aabbIndex =
      dev.buffer(aabb.index.size() * 4, kStorage, "AABB index", aabb.index.data());
  rawvk::Buffer* boxes = dev.buffer(aabb.boxes.size() * 4, kStorage, "AABBs", aabb.boxes.data());
  std::vector<rawvk::Binding> bindings(6);
  bindings[0] = {0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, tlas->handle()};
  const rawvk::Buffer* storage[5] = {rayBuf, results, candidates, aabbIndex, boxes};
  for (uint32_t i = 0; i < 5; ++i)
    bindings[i + 1] = {i + 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, storage[i]->buffer};
  if (o.pipeline) {
    rawvk::TracingDesc desc;
    for (const trace_io::PipelineStage& s : trace_io::pipelineStages())
      desc.stages.push_back({s.stage, s.spirv});
    desc.groups = trace_io::pipelineGroups();
    desc.raygenGroup = trace_io::kPipelineRaygenGroup;
    desc.missGroups = {trace_io::kPipelineMissGroup};
    desc.hitGroups = {trace_io::kPipelineHitGroups[0], trace_io::kPipelineHitGroups[1]};
    desc.bindings = bindings;
    desc.pushConstantBytes = 8;
    desc.flags = trace_io::pipelineUsesMicromaps(scene)
                     ? VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT
                     : 0;
    tracing = std::make_unique<rawvk::TracingProgram>(dev, desc);
    return;
  }
  if (shader.empty()) shader = trace_io::defaultShader(scene);
  std::vector<std::pair<uint32_t, uint32_t>> specialization;
  if (scene.khr) specialization.push_back({0, scene.enableOpacityMicromap ? 1u : 0u});
  program = std::make_unique<rawvk::ComputeProgram>(dev, shader, bindings, 8, specialization);
}

LayerTrace::LayerTrace(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LayerTrace::~LayerTrace() = default;

Result<std::unique_ptr<LayerTrace>> LayerTrace::create(const Scene& scene,
                                                       std::span<const uint32_t> shader,
                                                       const LayerTraceOptions& options) {
  if (Status s = validateScene(scene); !s) return s;
  auto impl = std::make_unique<Impl>();
  try {
    impl->build(scene, shader, options);
  } catch (const rawvk::Error& e) {
    // What the validation layer saw usually says why a call failed.
    std::string said;
    if (impl->device)
      for (const std::string& m : impl->device->messages()) said += "\n  validation: " + m;
    return Status::error(std::string("--layer: ") + e.what() + said);
  }
  return std::unique_ptr<LayerTrace>(new LayerTrace(std::move(impl)));
}

Result<std::vector<RayTrace>> LayerTrace::trace() {
  Impl& d = *impl_;
  if (d.rays == 0) return std::vector<RayTrace>{};
  try {
    VkCommandBuffer cb = d.device->begin();
    const uint32_t pc[2] = {d.rays, d.maxCandidates};
    if (d.tracing) {
      d.tracing->record(cb, pc, d.rays);
    } else {
      const trace_io::Groups groups = trace_io::groupsFor(d.rays);
      d.program->record(cb, pc, groups.x, groups.y);
    }
    rawvk::memoryBarrier(cb, VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                         VK_ACCESS_2_SHADER_STORAGE_WRITE_BIT, VK_PIPELINE_STAGE_2_HOST_BIT,
                         VK_ACCESS_2_HOST_READ_BIT);
    const auto t0 = std::chrono::steady_clock::now();
    d.device->submitAndWait(cb);
    d.lastDispatch = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  } catch (const rawvk::Error& e) {
    return Status::error(std::string("--layer: ") + e.what());
  }
  return trace_io::readTraces(d.results->as<trace_io::GpuResult>(),
                              d.candidates->as<trace_io::GpuCandidate>(), d.rays, d.maxCandidates);
}

double LayerTrace::lastDispatchSeconds() const { return impl_->lastDispatch; }
double LayerTrace::moduleSeconds() const {
  return impl_->program ? impl_->program->moduleSeconds : 0;
}
double LayerTrace::pipelineSeconds() const {
  return impl_->program ? impl_->program->pipelineSeconds : 0;
}
std::vector<std::string> LayerTrace::validationMessages() const {
  return impl_->device->messages();
}
std::string LayerTrace::layerSource() const { return impl_->device->layerSource; }

}  // namespace ommx
