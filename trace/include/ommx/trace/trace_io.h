// What ommx-trace's shader (trace/shaders/trace_body.glsl) reads and writes,
// shared by the device paths (device_scene.cpp through the library,
// layer_trace.cpp through the layer, and the layer benchmark's baseline):
// the std430 structures, the AABB tables, and the results read back into
// RayTraces.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <span>
#include <vector>

#include "ommx/core/scene.h"
#include "ommx/core/status.h"
#include "ommx/runtime/scene_tables.h"

namespace ommx::trace_io {

struct GpuRay {
  float originTMin[4], directionTMax[4];
  uint32_t cullMask, flags, confirm, pad;
};
struct GpuCandidate {
  uint32_t type, instance, geometry, primitive;
  float t;
  uint32_t pad[3];
};
struct GpuResult {
  uint32_t candidateCount, type, instance, geometry, primitive;
  float t, u, v;
};

std::vector<GpuRay> gpuRays(const Scene& scene);

// The shader's boxes (binding 5, six floats each) and their index (binding
// 4): index[instance] = where that instance's BLAS's per-geometry first-box
// indices start in `index`.
struct AabbTables {
  std::vector<uint32_t> index;
  std::vector<float> boxes;
};
AabbTables aabbTables(const Scene& scene);

// The default shader of the scene's mode (trace_ext.comp or trace_khr.comp).
std::span<const uint32_t> defaultShader(const Scene& scene);

// The ray tracing pipeline of --pipeline (trace/shaders/pipeline), as the
// application writes it: stages raygen | miss | closest-hit | any-hit |
// intersection; groups raygen, miss, triangles {closest-hit, any-hit},
// procedural {closest-hit, intersection} (AABB instances use hit record 1).
struct PipelineStage {
  VkShaderStageFlagBits stage;
  std::span<const uint32_t> spirv;
};
std::vector<PipelineStage> pipelineStages();
std::vector<VkRayTracingShaderGroupCreateInfoKHR> pipelineGroups();
inline constexpr uint32_t kPipelineRaygenGroup = 0, kPipelineMissGroup = 1;
inline constexpr uint32_t kPipelineHitGroups[2] = {2, 3};
// Whether micromaps apply to the scene's pipeline (its
// VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT): always under EXT
// semantics, per the KHR scene's switch.
bool pipelineUsesMicromaps(const Scene& scene);

// Workgroups for `rays`: rows of at most 4096 groups of 64
// (maxComputeWorkGroupCount[0] may be 65535).
struct Groups {
  uint32_t x, y;
};
Groups groupsFor(uint32_t rays);

// The emulation's description of a scene geometry (for EmulatedBlas::create).
// A micromap binding's indices are written in their index type into a new
// element of `indexStorage`, which must outlive the description.
GeometryDesc geometryDesc(const Scene& scene, const SceneGeometry& geometry,
                          std::vector<std::vector<uint8_t>>& indexStorage);

// The driver's instance of a scene instance, referring to `blasAddress`;
// custom index, mask and flags truncated to their Vulkan widths.
VkAccelerationStructureInstanceKHR driverInstance(const SceneInstance& instance,
                                                  uint64_t blasAddress);

// The instance's hit record offset for --pipeline: AABB hits take hit record
// 1, the procedural group (a BLAS holds one kind of geometry); ray queries
// ignore the offset.
uint32_t pipelineHitRecordOffset(const Scene& scene, const SceneInstance& instance);

Result<std::vector<RayTrace>> readTraces(const GpuResult* results, const GpuCandidate* candidates,
                                         uint32_t rays, uint32_t maxCandidates);

}  // namespace ommx::trace_io
