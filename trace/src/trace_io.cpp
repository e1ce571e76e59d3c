#include "ommx/trace/trace_io.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "kTraceExtSpv.h"
#include "kTraceKhrSpv.h"
#include "kTracePipelineAnyHitSpv.h"
#include "kTracePipelineClosestHitSpv.h"
#include "kTracePipelineIntersectionSpv.h"
#include "kTracePipelineMissSpv.h"
#include "kTracePipelineRaygenSpv.h"
#include "ommx/passes/lower_ray_tracing.h"

namespace ommx::trace_io {

GeometryDesc geometryDesc(const Scene& scene, const SceneGeometry& g,
                          std::vector<std::vector<uint8_t>>& indexStorage) {
  GeometryDesc desc;
  desc.type = g.aabbs ? GeometryDesc::Type::kAabbs : GeometryDesc::Type::kTriangles;
  desc.primitiveCount = g.primitiveCount();
  desc.flags = g.opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
  // Partitions are built from the geometry's vertices with new indices.
  desc.vertexIndices = g.indices;
  if (g.opacityMicromap) {
    const SceneMicromapBinding& m = *g.opacityMicromap;
    TrianglesOpacityMicromap binding;
    binding.indexType = MicromapIndexType(m.indexType);
    binding.baseTriangle = m.baseTriangle;
    binding.micromap = m.micromap < 0 ? nullptr : &scene.micromaps[size_t(m.micromap)];
    if (const uint32_t size = indexTypeSize(m.indexType)) {
      std::vector<uint8_t>& bytes = indexStorage.emplace_back(m.indices.size() * size);
      for (size_t i = 0; i < m.indices.size(); ++i) {
        const uint32_t raw =
            uint32_t(uint64_t(m.indices[i]));  // -1..-4 become their unsigned casts
        std::memcpy(bytes.data() + i * size, &raw, size);
      }
      binding.indexData = bytes.data();
      binding.indexStride = size;
    }
    desc.opacityMicromap = binding;
  }
  return desc;
}

VkAccelerationStructureInstanceKHR driverInstance(const SceneInstance& si, uint64_t blasAddress) {
  VkAccelerationStructureInstanceKHR inst{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) inst.transform.matrix[r][c] = si.transform[r][c];
  inst.instanceCustomIndex = si.customIndex & 0xFFFFFF;
  inst.mask = si.mask & 0xFF;
  inst.flags = si.flags & 0xFF;
  inst.accelerationStructureReference = blasAddress;
  return inst;
}

uint32_t pipelineHitRecordOffset(const Scene& scene, const SceneInstance& si) {
  const auto& geometries = scene.blases[si.blas].geometries;
  return !geometries.empty() && geometries[0].aabbs ? 1 : 0;
}

std::vector<GpuRay> gpuRays(const Scene& scene) {
  std::vector<GpuRay> rays(scene.rays.size());
  for (size_t i = 0; i < rays.size(); ++i) {
    const SceneRay& r = scene.rays[i];
    rays[i] = {{r.origin[0], r.origin[1], r.origin[2], r.tMin},
               {r.direction[0], r.direction[1], r.direction[2], r.tMax},
               r.cullMask,
               r.flags,
               r.confirm ? 1u : 0u,
               0};
  }
  return rays;
}

AabbTables aabbTables(const Scene& scene) {
  AabbTables t;
  t.index.assign(scene.instances.size(), 0);
  std::vector<uint32_t> blasStart;  // per BLAS: where its per-geometry entries start
  for (const SceneBlas& b : scene.blases) {
    blasStart.push_back(uint32_t(t.index.size()));
    for (const SceneGeometry& g : b.geometries) {
      t.index.push_back(uint32_t(t.boxes.size() / 6));
      if (g.aabbs)
        for (const auto& box : g.boxes) t.boxes.insert(t.boxes.end(), box.begin(), box.end());
    }
  }
  for (size_t i = 0; i < scene.instances.size(); ++i)
    t.index[i] = blasStart[scene.instances[i].blas];
  return t;
}

std::span<const uint32_t> defaultShader(const Scene& scene) {
  return scene.khr ? std::span<const uint32_t>(kTraceKhrSpv)
                   : std::span<const uint32_t>(kTraceExtSpv);
}

std::vector<PipelineStage> pipelineStages() {
  return {{VK_SHADER_STAGE_RAYGEN_BIT_KHR, kTracePipelineRaygenSpv},
          {VK_SHADER_STAGE_MISS_BIT_KHR, kTracePipelineMissSpv},
          {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, kTracePipelineClosestHitSpv},
          {VK_SHADER_STAGE_ANY_HIT_BIT_KHR, kTracePipelineAnyHitSpv},
          {VK_SHADER_STAGE_INTERSECTION_BIT_KHR, kTracePipelineIntersectionSpv}};
}

std::vector<VkRayTracingShaderGroupCreateInfoKHR> pipelineGroups() {
  const uint32_t u = VK_SHADER_UNUSED_KHR;
  return {shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, u, u, u),
          shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, u, u, u),
          shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, u, 2, 3, u),
          shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, u, 2, u, 4)};
}

bool pipelineUsesMicromaps(const Scene& scene) { return !scene.khr || scene.enableOpacityMicromap; }

Groups groupsFor(uint32_t rays) {
  const uint32_t groups = (rays + 63) / 64;
  return {std::min(groups, 4096u), (groups + 4095) / 4096};
}

Result<std::vector<RayTrace>> readTraces(const GpuResult* res, const GpuCandidate* cand, uint32_t n,
                                         uint32_t maxCandidates) {
  std::vector<RayTrace> out(n);
  for (uint32_t i = 0; i < n; ++i) {
    if (res[i].candidateCount > maxCandidates)
      return Status::error(
          "rays[" + std::to_string(i) + "]: " + std::to_string(res[i].candidateCount) +
          " candidates exceed the recording limit of " + std::to_string(maxCandidates));
    for (uint32_t c = 0; c < res[i].candidateCount; ++c) {
      const GpuCandidate& g = cand[size_t(i) * maxCandidates + c];
      out[i].candidates.push_back({g.type, g.instance, g.geometry, g.primitive, g.t});
    }
    out[i].committed = {res[i].type, res[i].instance, res[i].geometry, res[i].primitive,
                        res[i].t,    res[i].u,        res[i].v};
  }
  return out;
}

}  // namespace ommx::trace_io
