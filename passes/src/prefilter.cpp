// mayNeedMicromapLowering: the cheap test the layer runs on every shader
// module before deciding to lower it.
#include <spirv/unified1/spirv.h>

#include "ommx/constants.h"
#include "ommx/passes/lower_opacity_micromap.h"

namespace ommx {

bool mayNeedMicromapLowering(std::span<const uint32_t> spirv) {
  constexpr size_t kHeaderWords = 5;
  if (spirv.size() < kHeaderWords || spirv[0] != 0x07230203u) return false;
  // The logical layout puts every OpCapability first: the scan ends at the
  // first other instruction.
  for (size_t at = kHeaderWords; at < spirv.size();) {
    const uint32_t count = spirv[at] >> 16, opcode = spirv[at] & 0xFFFFu;
    if (count == 0 || count > spirv.size() - at) return false;
    if (opcode != SpvOpCapability) return false;
    if (count >= 2) {
      const uint32_t capability = spirv[at + 1];
      if (capability == SpvCapabilityRayQueryKHR ||
          capability == SpvCapabilityRayQueryProvisionalKHR ||
          capability == OMMX_SPV_CAPABILITY_RAY_TRACING_OPACITY_MICROMAP ||
          capability == OMMX_SPV_CAPABILITY_OPACITY_MICROMAP_EXECUTION_MODE)
        return true;
    }
    at += count;
  }
  return false;
}

}  // namespace ommx
