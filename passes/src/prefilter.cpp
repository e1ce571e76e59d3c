// scanCapabilities: the cheap test the layer runs on every shader module
// before deciding to lower it.
#include <spirv/unified1/spirv.h>

#include "ommx/constants.h"
#include "ommx/passes/lower_ray_queries.h"

namespace ommx {

CapabilityScan scanCapabilities(std::span<const uint32_t> spirv) {
  constexpr size_t kHeaderWords = 5;
  CapabilityScan scan;
  if (spirv.size() < kHeaderWords || spirv[0] != 0x07230203u) return scan;
  // The logical layout puts every OpCapability first: the scan ends at the
  // first other instruction.
  for (size_t at = kHeaderWords; at < spirv.size();) {
    const uint32_t count = spirv[at] >> 16, opcode = spirv[at] & 0xFFFFu;
    if (opcode != SpvOpCapability || count < 2 || count > spirv.size() - at) break;
    switch (spirv[at + 1]) {
      case SpvCapabilityRayQueryKHR:
      case SpvCapabilityRayQueryProvisionalKHR:
        scan.rayQuery = true;
        break;
      case OMMX_SPV_CAPABILITY_RAY_TRACING_OPACITY_MICROMAP:
      case OMMX_SPV_CAPABILITY_OPACITY_MICROMAP_EXECUTION_MODE:
        scan.opacityMicromap = true;
        break;
      case SpvCapabilityRayTracingKHR:
        scan.rayTracing = true;
        break;
      default:
        break;
    }
    at += count;
  }
  return scan;
}

bool mayNeedMicromapLowering(std::span<const uint32_t> spirv) {
  const CapabilityScan scan = scanCapabilities(spirv);
  return scan.rayQuery || scan.opacityMicromap;
}

}  // namespace ommx
