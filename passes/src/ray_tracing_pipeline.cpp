// Lowering a whole ray tracing pipeline (or pipeline library): what
// vkCreateRayTracingPipelinesKHR gets instead of the application's create
// info. In order (docs/ray-tracing.md, "Pipelines"):
//
//   1. refuse motion blur; take the micromap bit out of the flags (the
//      driver does not know it) and remember it: it says whether micromaps
//      apply to the pipeline's traversals;
//   2. one table binding for every stage: explicit, else the libraries', else
//      one past the highest descriptor set any stage uses; in layer mode
//      (RegistryBackend) none, and every library must be layer mode's with
//      the same registry;
//   3. lower each stage on its own (ray_tracing_stage.cpp);
//   4. give every triangle hit group without an any-hit shader the supplied
//      one, appended after the application's stages so that every index the
//      groups hold stays valid; group count and order (so handles and the SBT
//      layout) are unchanged.
#include <spirv/unified1/spirv.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <set>
#include <variant>

#include "ommx/passes/lower_ray_tracing.h"
#include "spirv_module.h"

namespace ommx {

namespace {

const char* stageName(VkShaderStageFlagBits stage) {
  switch (stage) {
    case VK_SHADER_STAGE_RAYGEN_BIT_KHR:
      return "ray generation";
    case VK_SHADER_STAGE_ANY_HIT_BIT_KHR:
      return "any-hit";
    case VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR:
      return "closest-hit";
    case VK_SHADER_STAGE_MISS_BIT_KHR:
      return "miss";
    case VK_SHADER_STAGE_INTERSECTION_BIT_KHR:
      return "intersection";
    case VK_SHADER_STAGE_CALLABLE_BIT_KHR:
      return "callable";
    default:
      return nullptr;
  }
}

std::string at(size_t stage, VkShaderStageFlagBits kind) {
  const char* name = stageName(kind);
  return "stages[" + std::to_string(stage) + "] (" + (name ? name : "?") + ")";
}

struct Bindings {
  uint32_t nextFreeSet = 0;  // one past the highest descriptor set, 0 if none
  std::map<std::pair<uint32_t, uint32_t>, std::string> used;  // (set, binding) -> variable
};

// The descriptors a module declares, but for an ommx table of its own
// (glsl/ommx/tables.glsl included by hand), which is the same buffer.
Result<Bindings> bindingsOf(std::span<const uint32_t> spirv) {
  Result<spirv::Module> m = spirv::parseModule(spirv);
  if (!m) return m.status();
  std::map<uint32_t, std::pair<uint32_t, uint32_t>> of;
  for (const spirv::Instruction& a : m->annotations) {
    if (a.opcode() != SpvOpDecorate) continue;
    if (a.words[2] == SpvDecorationDescriptorSet) of[a.words[1]].first = a.words[3];
    if (a.words[2] == SpvDecorationBinding) of[a.words[1]].second = a.words[3];
  }
  std::set<uint32_t> tableBlocks, tableVariables;
  for (const spirv::Instruction& d : m->debug)
    if (d.opcode() == SpvOpName && d.literalString(2) == "OmmxTables")
      tableBlocks.insert(d.words[1]);
  std::map<uint32_t, uint32_t> pointee;
  for (const spirv::Instruction& g : m->globals)
    if (g.opcode() == SpvOpTypePointer) pointee[g.resultId()] = g.words[3];
  std::map<uint32_t, const spirv::Instruction*> variables;
  for (const spirv::Instruction& g : m->globals)
    if (g.opcode() == SpvOpVariable) {
      variables[g.resultId()] = &g;
      if (tableBlocks.count(pointee[g.typeId()])) tableVariables.insert(g.resultId());
    }
  Bindings b;
  for (const auto& [var, sb] : of) {
    if (!variables.count(var)) continue;
    b.nextFreeSet = std::max(b.nextFreeSet, sb.first + 1);
    if (!tableVariables.count(var)) b.used[sb] = spirv::describe(*variables[var]);
  }
  return b;
}

std::string hex(uint64_t v) {
  char s[24];
  std::snprintf(s, sizeof s, "0x%llx", static_cast<unsigned long long>(v));
  return s;
}

std::string modeOf(const std::optional<uint64_t>& registry) {
  return registry ? "layer mode (RegistryBackend address " + hex(*registry) + ")" : "table mode";
}

// A library's stages read the table or the registry as they were lowered;
// linked into a pipeline of the other mode (or another registry) they would
// read a descriptor the layout lacks or another device's records.
Status checkLibraryModes(const RayTracingPipelineInput& input) {
  for (size_t i = 0; i < input.libraries.size(); ++i) {
    const auto& l = input.libraries[i];
    const auto library = registryAddressOf(l.backend), pipeline = registryAddressOf(input.backend);
    if (library != pipeline)
      return Status::error("error: pLibraries[" + std::to_string(i) + "] was lowered in " +
                           modeOf(library) + " but the pipeline linking it is in " +
                           modeOf(pipeline) + "; a pipeline and its libraries " +
                           "must be lowered in one mode");
  }
  return {};
}

}  // namespace

Result<RayTracingPipelineOutput> RayTracingLowering::lowerPipeline(
    const RayTracingPipelineInput& input) const {
  // 1. Flags.
  if (input.flags & kPipelineCreateRayTracingAllowMotion)
    return Status::error(
        "error: pipeline flags: VK_PIPELINE_CREATE_RAY_TRACING_ALLOW_MOTION_BIT_NV is not "
        "supported: ommx cannot emulate micromaps for motion instances");
  RayTracingPipelineOutput out;
  out.micromapsEnabled = (input.flags & kPipelineCreateRayTracingOpacityMicromap) != 0;
  out.flags = input.flags & ~kPipelineCreateRayTracingOpacityMicromap;

  // 2. Table binding (layer mode: none).
  if (Status s = checkLibraryModes(input); !s) return s;
  const auto* table = std::get_if<TableBackend>(&input.backend);
  const bool layerMode = table == nullptr;
  // Table mode: every library holds a TableBinding (checkLibraryModes).
  auto tableOf = [](const RayTracingPipelineInput::Library& l) {
    return std::get<TableBinding>(l.backend);
  };
  for (size_t i = 0; i < input.libraries.size(); ++i) {
    const auto& l = input.libraries[i];
    if (l.micromapsEnabled != out.micromapsEnabled)
      return Status::error("error: pLibraries[" + std::to_string(i) + "] was " +
                           (l.micromapsEnabled ? "" : "not ") +
                           "created with VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT "
                           "but the pipeline linking it was " +
                           (out.micromapsEnabled ? "" : "not"));
    if (layerMode) continue;
    const TableBinding lt = tableOf(l), first = tableOf(input.libraries[0]);
    if (lt != first)
      return Status::error("error: pLibraries[" + std::to_string(i) +
                           "] binds the ommx table at set " + std::to_string(lt.set) + " binding " +
                           std::to_string(lt.binding) + ", pLibraries[0] at set " +
                           std::to_string(first.set) + " binding " + std::to_string(first.binding));
  }
  TableBinding bound;
  if (!layerMode) {
    if (table->set) {
      bound.set = *table->set;
    } else if (!input.libraries.empty()) {
      bound.set = tableOf(input.libraries[0]).set;
    } else {
      for (size_t i = 0; i < input.stages.size(); ++i) {
        auto b = bindingsOf(input.stages[i].spirv);
        if (!b) return Status::error(at(i, input.stages[i].stage) + ": " + b.message());
        bound.set = std::max(bound.set, b->nextFreeSet);
      }
    }
    bound.binding =
        table->binding.value_or(input.libraries.empty() ? 0u : tableOf(input.libraries[0]).binding);
    for (const auto& l : input.libraries)
      if (const TableBinding lt = tableOf(l); lt != bound)
        return Status::error("error: the libraries bind the ommx table at set " +
                             std::to_string(lt.set) + " binding " + std::to_string(lt.binding) +
                             ", this pipeline at set " + std::to_string(bound.set) + " binding " +
                             std::to_string(bound.binding));
  }

  // The table's descriptor is in the pipeline layout for every stage, so no
  // stage may use it, whether or not that stage reads the table.
  for (size_t i = 0; i < input.stages.size() && !layerMode; ++i) {
    auto b = bindingsOf(input.stages[i].spirv);
    if (!b) return Status::error(at(i, input.stages[i].stage) + ": " + b.message());
    if (auto u = b->used.find({bound.set, bound.binding}); u != b->used.end())
      return Status::error(at(i, input.stages[i].stage) + ": error: " + u->second +
                           ": descriptor set " + std::to_string(bound.set) + " binding " +
                           std::to_string(bound.binding) +
                           " is already used by the stage; choose another for the ommx table");
  }

  RayTracingStageOptions options;
  if (layerMode) {
    options.backend = input.backend;
    out.backend = std::get<RegistryBackend>(input.backend);
  } else {
    options.backend = TableBackend{bound.set, bound.binding};
    out.backend = bound;
  }
  options.micromapsEnabled = out.micromapsEnabled;
  options.validation = input.validation;

  // 3. Stages. An any-hit stage reads the barycentrics from its hit
  // attribute only if a triangle hit group names it: one that only
  // procedural groups name gets the intersection shader's attributes, of
  // any type, and its prologue needs none (nor does one no group names).
  const bool trianglesSkipped =
      (input.flags & VK_PIPELINE_CREATE_RAY_TRACING_SKIP_TRIANGLES_BIT_KHR) != 0;
  std::set<uint32_t> triangleAnyHits;
  for (const VkRayTracingShaderGroupCreateInfoKHR& g : input.groups)
    if (g.type == VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR && !trianglesSkipped)
      triangleAnyHits.insert(g.anyHitShader);
  for (size_t i = 0; i < input.stages.size(); ++i) {
    const RayTracingStageInput& s = input.stages[i];
    if (!stageName(s.stage))
      return Status::error("error: " + at(i, s.stage) + ": VkShaderStageFlagBits 0x" +
                           std::to_string(uint32_t(s.stage)) + " is not a ray-tracing stage");
    options.triangleHits =
        s.stage != VK_SHADER_STAGE_ANY_HIT_BIT_KHR || triangleAnyHits.count(uint32_t(i)) != 0;
    auto lowered = lowerStage(s.spirv, options);
    if (!lowered) return Status::error(at(i, s.stage) + ": " + lowered.message());
    for (const std::string& note : lowered->notes)
      out.notes.push_back(at(i, s.stage) + ": " + note);
    out.stages.push_back({s.stage, std::move(lowered->spirv), false});
  }

  // 4. Groups.
  const uint32_t stageCount = uint32_t(input.stages.size());
  auto check = [&](size_t g, const char* field, uint32_t index,
                   std::initializer_list<VkShaderStageFlagBits> kinds) -> Status {
    if (index == VK_SHADER_UNUSED_KHR) return {};
    if (index >= stageCount)
      return Status::error("error: groups[" + std::to_string(g) + "]." + field + " = " +
                           std::to_string(index) + " but there are " + std::to_string(stageCount) +
                           " stages");
    for (VkShaderStageFlagBits k : kinds)
      if (input.stages[index].stage == k) return {};
    return Status::error("error: groups[" + std::to_string(g) + "]." + field + " names " +
                         at(index, input.stages[index].stage) + ", a stage of the wrong kind");
  };
  uint32_t supplied = VK_SHADER_UNUSED_KHR;
  options.triangleHits = true;  // the supplied any-hit serves triangle groups
  for (size_t g = 0; g < input.groups.size(); ++g) {
    VkRayTracingShaderGroupCreateInfoKHR group = input.groups[g];
    group.pNext = nullptr;
    Status s;
    if (group.type == VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR) {
      s = check(g, "generalShader", group.generalShader,
                {VK_SHADER_STAGE_RAYGEN_BIT_KHR, VK_SHADER_STAGE_MISS_BIT_KHR,
                 VK_SHADER_STAGE_CALLABLE_BIT_KHR});
    } else {
      s = check(g, "closestHitShader", group.closestHitShader,
                {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR});
      if (s) s = check(g, "anyHitShader", group.anyHitShader, {VK_SHADER_STAGE_ANY_HIT_BIT_KHR});
      if (s && group.type == VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR)
        s = check(g, "intersectionShader", group.intersectionShader,
                  {VK_SHADER_STAGE_INTERSECTION_BIT_KHR});
    }
    if (!s) return s;
    // Natively a triangle group without any-hit accepts what reaches it; here
    // the driver hands it candidates micromaps drop or the stripped ray flags
    // cull, so it gets the any-hit that does exactly that and nothing else.
    if (group.type == VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR &&
        group.anyHitShader == VK_SHADER_UNUSED_KHR && !trianglesSkipped) {
      if (supplied == VK_SHADER_UNUSED_KHR) {
        auto anyHit = suppliedAnyHit(options);
        if (!anyHit) return Status::error("the supplied any-hit shader: " + anyHit.message());
        for (const std::string& note : anyHit->notes)
          out.notes.push_back("the supplied any-hit shader: " + note);
        supplied = uint32_t(out.stages.size());
        out.stages.push_back({VK_SHADER_STAGE_ANY_HIT_BIT_KHR, std::move(anyHit->spirv), true});
        ++out.suppliedAnyHits;
      }
      group.anyHitShader = supplied;
    }
    out.groups.push_back(group);
  }
  return out;
}

}  // namespace ommx
