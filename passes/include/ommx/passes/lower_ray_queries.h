// Lowering opacity-micromap ray queries to plain ray queries.
//
// Input: SPIR-V that uses SPV_EXT/KHR_opacity_micromap (GLSL_EXT_opacity_
// micromap, GLSL_EXT_opacity_micromap_ray_query_mode), or any ray-query
// shader that may trace a scene with micromaps. Output: SPIR-V for any
// Vulkan 1.2+ driver with VK_KHR_ray_query, with the same results, reading
// the micromaps from the ommx table buffer (docs/table-layout.md), or, in
// layer mode, from the ommx layer's registry through device addresses
// (glsl/ommx/registry_layout.h; docs/lowering.md, "Layer mode").
//
// Thread-safe: a RayQueryLowering holds only immutable state; run() may be
// called from many threads at once.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "ommx/core/status.h"
#include "ommx/passes/backend.h"
#include "ommx/passes/validation.h"

namespace ommx {

enum class MicromapSemantics {
  kAuto,  // KHR when the module declares OpacityMicromapIdKHR (or its capability/extension), else
          // EXT
  kExt,   // every ray query sees micromaps
  kKhr,   // only entry points whose OpacityMicromapIdKHR operand is (or is specialised) true
};

struct LoweringOptions {
  MicromapSemantics semantics = MicromapSemantics::kAuto;
  // Where the micromaps are read (ommx/passes/backend.h): TableBackend, the
  // table buffer (defaults: set = one past the highest descriptor set the
  // module uses, 0 if none; binding 0), or RegistryBackend, layer mode: the
  // layer's registry at a device address baked into the module, no
  // descriptor added; custom index reads then return the application's
  // custom index from the registry.
  Backend backend = TableBackend{};
  // The spirv-val rules the output is checked with (ommx/passes/validation.h:
  // an output that fails them is an error only when the input passes them).
  ValidationOptions validation;
  // Set by RayTracingLowering (ommx/passes/lower_ray_tracing.h), which lowers
  // any-hit shaders and OpTraceRayKHR itself after this pass: they are then
  // left alone instead of refused.
  bool rayTracingStage = false;
};

struct LoweringStats {
  MicromapSemantics semantics = MicromapSemantics::kExt;  // the semantics applied
  uint32_t rayQueryObjects = 0;    // ray-query variables and parameters given flag shadows
  uint32_t initializeSites = 0;    // OpRayQueryInitializeKHR rewritten
  uint32_t proceedSites = 0;       // OpRayQueryProceedKHR rewritten
  uint32_t fusedProceedSites = 0;  // of which loop conditions, filtered in the application's loop
  uint32_t otherSites =
      0;  // GetRayFlags / CandidateAABBOpaque / geometry, primitive index replaced
  uint32_t customIndexSites = 0;  // InstanceCustomIndex reads replaced (layer mode)
  // The table's set and binding (TableBinding{0, 0} when none was bound), or
  // in layer mode the registry address baked in.
  ResolvedBackend backend = TableBinding{};
  bool tableBound = false;           // false when the module has no ray queries, and in layer mode
  uint32_t declarationsRemoved = 0;  // capabilities, extensions, modes of the extension
};

struct LoweringResult {
  std::vector<uint32_t> spirv;
  LoweringStats stats;
  // One line each: what the caller should know although the lowering
  // succeeded (validation skipped, and why).
  std::vector<std::string> notes;
};

class RayQueryLowering {
 public:
  RayQueryLowering();
  ~RayQueryLowering();
  RayQueryLowering(const RayQueryLowering&) = delete;
  RayQueryLowering& operator=(const RayQueryLowering&) = delete;

  // Errors read "error: word <offset> (Op<name> %<id>): <what>" for the
  // instruction that was refused.
  Result<LoweringResult> run(std::span<const uint32_t> spirv,
                             const LoweringOptions& options = {}) const;

  struct Library;  // the parsed helper module; defined by the implementation

 private:
  // Runs this pass on its own in-memory module, before its stage pass.
  friend class RayTracingLowering;
  std::unique_ptr<const Library> library_;
};

// What a module's capability section declares, read from the header and
// the capabilities that open every module (no parse, no allocation), for the
// layer to call at vkCreateShaderModule. The scan ends at the first other
// instruction; on anything that is not SPIR-V it finds nothing, and a
// section cut short (an instruction of fewer than 2 words or past the end)
// ends it there: such a module goes to the driver as the application gave
// it.
struct CapabilityScan {
  bool rayQuery = false;         // RayQueryKHR or RayQueryProvisionalKHR
  bool opacityMicromap = false;  // RayTracingOpacityMicromapEXT or its execution-mode capability
  bool rayTracing = false;       // RayTracingKHR: a ray-tracing pipeline stage
};
CapabilityScan scanCapabilities(std::span<const uint32_t> spirv);

// Whether `spirv` may need the pass: it declares a ray-query or opacity
// micromap capability (scanCapabilities).
bool mayNeedMicromapLowering(std::span<const uint32_t> spirv);

// One-shot convenience; parses the embedded library each call.
Result<LoweringResult> lowerOpacityMicromaps(std::span<const uint32_t> spirv,
                                             const LoweringOptions& options = {});

const char* toString(MicromapSemantics semantics);

}  // namespace ommx
