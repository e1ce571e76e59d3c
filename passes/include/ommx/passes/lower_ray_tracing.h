// Lowering ray tracing pipelines (traceRayEXT, any-hit, intersection,
// closest-hit and miss shaders) for micromaps emulated from the ommx table
// buffer. docs/ray-tracing.md describes each step.
//
//   RayTracingLowering rt;                       // parses its helpers once
//   auto stage = rt.lowerStage(spirv, options);  // one stage, as ommx-opt does
//   auto pipeline = rt.lowerPipeline(input);     // what vkCreateRayTracingPipelinesKHR gets
//
// Thread-safe: a RayTracingLowering holds only immutable state.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "ommx/core/status.h"
#include "ommx/passes/lower_ray_queries.h"

namespace ommx {

// VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT, in VkPipelineCreateFlags
// and VkPipelineCreateFlags2 alike (headers without the extension lack it).
inline constexpr uint64_t kPipelineCreateRayTracingOpacityMicromap = 0x01000000ull;
// VK_PIPELINE_CREATE_RAY_TRACING_ALLOW_MOTION_BIT_NV: motion blur is refused.
inline constexpr uint64_t kPipelineCreateRayTracingAllowMotion = 0x00100000ull;

// A shader group as RayTracingPipelineInput::groups (and the driver) take
// it; VK_SHADER_UNUSED_KHR where the group has no such shader.
inline VkRayTracingShaderGroupCreateInfoKHR shaderGroup(VkRayTracingShaderGroupTypeKHR type,
                                                        uint32_t general, uint32_t closestHit,
                                                        uint32_t anyHit, uint32_t intersection) {
  VkRayTracingShaderGroupCreateInfoKHR g{
      VK_STRUCTURE_TYPE_RAY_TRACING_SHADER_GROUP_CREATE_INFO_KHR};
  g.type = type;
  g.generalShader = general;
  g.closestHitShader = closestHit;
  g.anyHitShader = anyHit;
  g.intersectionShader = intersection;
  return g;
}

struct RayTracingStageOptions {
  // Where the micromaps are read (ommx/passes/backend.h). TableBackend: where
  // the table buffer is bound; every stage of a pipeline must agree, so
  // lowerPipeline chooses one for all; defaults as for ray queries.
  // RegistryBackend, layer mode: the device address of the ommx layer's
  // registry, baked into the module. No descriptor is added; the prologues
  // and ray queries read the registry; reads of InstanceCustomIndexKHR in
  // hit stages return the application's custom index (the driver's is the
  // layer's TLAS slot); geometry and primitive indices are the driver's (the
  // layer does not partition); the module addresses PhysicalStorageBuffer64.
  Backend backend = TableBackend{};
  // Whether the pipeline opted in to micromaps
  // (VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT). Without it
  // micromap geometry is classified by its geometry opacity flag.
  bool micromapsEnabled = true;
  // Whether a triangle hit group of the pipeline names this any-hit stage
  // (lowerPipeline decides it from the groups). Only then, and only with
  // micromapsEnabled, does the prologue read the barycentrics from the hit
  // attribute; an any-hit that only procedural groups name keeps its
  // attribute (the intersection shader's, of any type) untouched.
  bool triangleHits = true;
  // Semantics of ray queries inside the stage (they are lowered too).
  MicromapSemantics rayQuerySemantics = MicromapSemantics::kAuto;
  ValidationOptions validation;  // as LoweringOptions::validation
};

struct RayTracingStageStats {
  uint32_t traceRaySites = 0;          // OpTraceRayKHR whose flags now carry the emulated bits
  uint32_t incomingFlagReads = 0;      // loads of IncomingRayFlagsKHR decoded
  uint32_t anyHitPrologues = 0;        // any-hit entry points given the classification prologue
  uint32_t intersectionPrologues = 0;  // intersection entry points given the culling prologue
  uint32_t hitIndexReads = 0;  // gl_GeometryIndexEXT / gl_PrimitiveID reads given the app's values
  uint32_t customIndexReads = 0;     // gl_InstanceCustomIndexEXT reads given the app's (layer mode)
  bool barycentricsRead = false;     // an any-hit prologue reads the hit attribute
  bool hitAttributeWidened = false;  // a 32-bit scalar hit attribute became a vec2 (its .x)
  // As LoweringStats::backend: the table's set and binding, or the registry
  // address baked in.
  ResolvedBackend backend = TableBinding{};
  bool tableBound = false;   // false when no prologue needed the table
  LoweringStats rayQueries;  // the ray queries of the stage, if any
};

struct RayTracingStageResult {
  std::vector<uint32_t> spirv;
  RayTracingStageStats stats;
  std::vector<std::string> notes;  // as LoweringResult::notes
};

// One stage of what the application passes to vkCreateRayTracingPipelinesKHR.
struct RayTracingStageInput {
  VkShaderStageFlagBits stage = VK_SHADER_STAGE_RAYGEN_BIT_KHR;
  std::span<const uint32_t> spirv;
};

struct RayTracingPipelineInput {
  // VkRayTracingPipelineCreateInfoKHR::flags, or VkPipelineCreateFlags2.
  uint64_t flags = 0;
  std::vector<RayTracingStageInput> stages;
  std::vector<VkRayTracingShaderGroupCreateInfoKHR> groups;
  // Pipeline libraries linked in (VkPipelineLibraryCreateInfoKHR), each the
  // result of lowerPipeline for that library: their mode (table or layer),
  // table binding or registry address, and micromap opt-in must match this
  // pipeline's.
  struct Library {
    ResolvedBackend backend = TableBinding{};  // RayTracingPipelineOutput::backend
    bool micromapsEnabled = true;
  };
  std::vector<Library> libraries;
  // TableBackend: where the table buffer goes; default: one past the highest
  // descriptor set any stage uses (or the libraries' binding), binding 0.
  // RegistryBackend: layer mode (RayTracingStageOptions::backend) for every
  // stage and the supplied any-hit: no table binding, the pipeline layout is
  // the application's as it is.
  Backend backend = TableBackend{};
  ValidationOptions validation;  // as LoweringOptions::validation
};

struct RayTracingPipelineOutput {
  // The flags to create the driver's pipeline with (no micromap bit).
  uint64_t flags = 0;
  // The stages in the application's order (so group indices stay valid),
  // then the any-hit shaders ommx supplies; `stage` of each is its kind.
  struct Stage {
    VkShaderStageFlagBits stage = VK_SHADER_STAGE_RAYGEN_BIT_KHR;
    std::vector<uint32_t> spirv;
    bool supplied = false;  // an any-hit ommx added ("main")
  };
  std::vector<Stage> stages;
  // The groups in the application's order: same count and order, so group
  // handles and the SBT layout are unchanged; a triangle hit group without an
  // any-hit shader names a supplied one.
  std::vector<VkRayTracingShaderGroupCreateInfoKHR> groups;
  bool micromapsEnabled = true;
  // Table mode: the set and binding where the stages read the table (the
  // layout must have it). Layer mode: the input's registry address.
  ResolvedBackend backend = TableBinding{};
  uint32_t suppliedAnyHits = 0;
  // The stages' notes (LoweringResult::notes), each prefixed with its stage.
  std::vector<std::string> notes;
};

// Where rayTracingPipelineInput finds what a VkRayTracingPipelineCreateInfoKHR
// only names: the SPIR-V of each VkShaderModule (stages may instead chain a
// VkShaderModuleCreateInfo, VK_KHR_maintenance5), and, for each library in
// pLibraryInfo, what lowerPipeline returned for it (nullopt: unknown).
struct RayTracingCreateInfoSources {
  std::function<std::span<const uint32_t>(VkShaderModule)> spirvOf;
  std::function<std::optional<RayTracingPipelineInput::Library>(VkPipeline)> libraryOf;
};

// What an application passes to vkCreateRayTracingPipelinesKHR, as the input
// of lowerPipeline: flags (VkPipelineCreateFlags2CreateInfoKHR in pNext takes
// their place, as in Vulkan), stages, groups, libraries. Errors name the
// member: "pStages[2]: ...".
Result<RayTracingPipelineInput> rayTracingPipelineInput(
    const VkRayTracingPipelineCreateInfoKHR& info, const RayTracingCreateInfoSources& sources);

class RayTracingLowering {
 public:
  RayTracingLowering();
  ~RayTracingLowering();
  RayTracingLowering(const RayTracingLowering&) = delete;
  RayTracingLowering& operator=(const RayTracingLowering&) = delete;

  // Lowers every ray-tracing entry point of a module on its own. Errors name
  // the refused instruction ("error: word <offset> (Op<name> %<id>): ...").
  Result<RayTracingStageResult> lowerStage(std::span<const uint32_t> spirv,
                                           const RayTracingStageOptions& options = {}) const;

  // The any-hit shader supplied to triangle hit groups without one, lowered
  // with `options` (its table binding must be the pipeline's).
  Result<RayTracingStageResult> suppliedAnyHit(const RayTracingStageOptions& options) const;

  // A whole pipeline (or pipeline library): every stage lowered with one table
  // binding, any-hit shaders supplied, the micromap flag taken out.
  Result<RayTracingPipelineOutput> lowerPipeline(const RayTracingPipelineInput& input) const;

  struct Library;  // the parsed helper module; defined by the implementation

 private:
  std::unique_ptr<const Library> library_;
  RayQueryLowering rayQueries_;
};

}  // namespace ommx
