// ommx-trace --layer: a Scene built and traced the way an application
// written against VK_EXT_opacity_micromap does it, with
// VK_LAYER_OMMX_opacity_micromap providing the extension. Micromaps are
// built with vkCmdBuildMicromapsEXT from device addresses, triangle
// geometry carries VkAccelerationStructureTrianglesOpacityMicromapEXT,
// instances carry the application's flags and custom index, and the shader
// reaches vkCreateShaderModule as compiled: the layer lowers it. The Vulkan
// side (rawvk) uses no ommx code; only the scene and the results are ommx
// values.
//
// Where the scene format goes beyond the EXT extension (it models KHR too):
// UINT8 micromap indices are widened to UINT16 (special patterns
// 0xFC..0xFF to 0xFFFC..0xFFFF), and MICROMAP_LOSSY (KHR only) is dropped
// from the BLAS flags (an exact micromap is one of the answers a lossy one
// allows). partitionOpaqueTriangles is a library option; the layer chooses.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "ommx/core/scene.h"
#include "ommx/core/status.h"

namespace ommx {

struct LayerTraceOptions {
  // The Khronos validation layer below the ommx layer, synchronization
  // validation on (when installed).
  bool validation = true;
  uint32_t maxCandidates = 64;  // recorded per ray; more is an error
  // Trace with the ray tracing pipeline of --pipeline (trace_io::pipelineStages,
  // given to vkCreateRayTracingPipelinesKHR unlowered: the layer lowers
  // them) instead of the compute shader.
  bool pipeline = false;
};

class LayerTrace {
 public:
  // Creates the instance and device with the layer (found next to the
  // executable or at the install location; an error when it is not loaded
  // or does not expose the extension), builds the scene in one submission,
  // and creates the pipeline from `shader` (the default for the scene's mode
  // when empty).
  static Result<std::unique_ptr<LayerTrace>> create(const Scene& scene,
                                                    std::span<const uint32_t> shader = {},
                                                    const LayerTraceOptions& options = {});
  ~LayerTrace();

  // One dispatch over every ray, read back.
  Result<std::vector<RayTrace>> trace();

  // Wall time of the last trace()'s submission (dispatch until idle).
  double lastDispatchSeconds() const;
  // vkCreateShaderModule and vkCreateComputePipelines of the trace shader.
  double moduleSeconds() const;
  double pipelineSeconds() const;
  std::vector<std::string> validationMessages() const;
  std::string layerSource() const;  // where the loader looked for it (rawvk::Device::layerSource)

 private:
  struct Impl;
  explicit LayerTrace(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace ommx
