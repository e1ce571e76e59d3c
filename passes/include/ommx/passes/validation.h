// The spirv-val rules a lowering is checked with, as the caller states them.
//
// A device's features decide what its driver accepts beyond the core rules
// (scalar block layout, LocalSizeId, ...); only the caller knows them, so
// every lowering (RayQueryLowering, RayTracingLowering) takes one
// ValidationOptions and checks its output with exactly these rules.
//
// When the output does not validate, the input is validated with the same
// rules: if the input fails too (SPIR-V newer than the packaged SPIRV-Tools,
// or rules the caller did not state), the lowering still succeeds and its
// result carries a note saying validation was skipped and why; if the input
// validates, the failure is a defect of ommx and an error
// ("error: ommx defect: ...").
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ommx/core/status.h"

namespace ommx {

// spirv-val's --target-env. kAuto takes it from the module's SPIR-V
// version: 1.6 -> vulkan1.3, anything older -> vulkan1.2 (Vulkan 1.2
// accepts every version up to 1.5, and VK_KHR_ray_query needs either
// Vulkan 1.2 or VK_KHR_spirv_1_4; a caller targeting a Vulkan 1.1 device
// says kVulkan1_1). kVulkan1_1 with a SPIR-V 1.4 module validates as
// vulkan1.1spv1.4 (VK_KHR_spirv_1_4).
enum class TargetEnv { kAuto, kVulkan1_1, kVulkan1_2, kVulkan1_3 };

struct ValidationOptions {
  // Run spirv-val on the output (the policy above).
  bool validate = true;
  TargetEnv targetEnv = TargetEnv::kAuto;
  // spirv-val's flags of the same names; each is a device feature:
  bool relaxBlockLayout = false;             // --relax-block-layout (VK_KHR_relaxed_block_layout)
  bool uniformBufferStandardLayout = false;  // --uniform-buffer-standard-layout
  bool scalarBlockLayout = false;            // --scalar-block-layout (scalarBlockLayout)
  bool workgroupScalarBlockLayout = false;   // --workgroup-scalar-block-layout
                                             // (workgroupMemoryExplicitLayoutScalarBlockLayout)
  bool skipBlockLayout = false;              // --skip-block-layout: no layout checks at all
  bool allowLocalSizeId = false;             // --allow-localsizeid (maintenance4)
  bool relaxLogicalPointer = false;          // --relax-logical-pointer (variablePointers*)
};

// "vulkan1.2" etc.; "auto" for kAuto.
const char* toString(TargetEnv env);

// The environment `options.targetEnv` means for a module of SPIR-V
// `version` (the header's word 1): never kAuto.
TargetEnv resolveTargetEnv(TargetEnv env, uint32_t version);

// Runs spirv-val with `options`' rules (whether or not options.validate is
// set). The error lists the validator's messages, "word N (OpFoo): ..." each
Status validateSpirv(std::span<const uint32_t> spirv, const ValidationOptions& options);

// The policy above, for a lowering of `input` into `output`; `what` names
// the output in the defect error ("the lowered module"). Adds at most one
// note. Nothing is checked when options.validate is false.
Status validateLowering(std::span<const uint32_t> input, std::span<const uint32_t> output,
                        const ValidationOptions& options, const std::string& what,
                        std::vector<std::string>& notes);

}  // namespace ommx
