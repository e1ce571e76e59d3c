// ommx-trace --pipeline: a Scene traced by a ray tracing pipeline whose
// stages went through ommx::RayTracingLowering (docs/ray-tracing.md), with
// the same results as the ray-query shader (docs/scene-format.md).
#pragma once

#include <vector>

#include "ommx/core/scene.h"
#include "ommx/vkutil/context.h"

namespace ommx::vk {

// KHR scenes map to the pipeline flag: enableOpacityMicromap true is a
// pipeline created with VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT.
Result<std::vector<RayTrace>> tracePipelineOnDevice(Context& context, const Scene& scene,
                                                    uint32_t maxCandidates = 64);

}  // namespace ommx::vk
