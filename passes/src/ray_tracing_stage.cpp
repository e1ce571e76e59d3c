// Lowering one ray-tracing stage. It reads top-down as the transformation
// (docs/ray-tracing.md):
//
//   1. the module's ray queries go through the ray-query pass first (which
//      also removes the extension's declarations); then
//   2. refuse what cannot be lowered (NV ray tracing, motion blur);
//   3. OpTraceRayKHR: the driver gets the flags without Opaque, CullNoOpaque
//      and 0x400, which ride in carrier bits instead (ommx/ray_flags_carrier.h);
//   4. every load of IncomingRayFlagsKHR takes the carrier bits back out, so
//      the application reads the flags it traced with;
//   5. any-hit entry points start with a prologue that classifies the
//      candidate (ommxAnyHitOutcome): ignored and culled ones call
//      OpIgnoreIntersectionKHR, opaque ones return (accepted, the
//      application's any-hit does not run), non-opaque ones run the body;
//   6. intersection entry points start with a prologue that returns without
//      reporting when the AABB is culled (ommxIntersectionOutcome);
//   6a. hit stages' reads of gl_GeometryIndexEXT and gl_PrimitiveID return
//      the application's values where the runtime partitioned geometry
//      (ommxAppGeometryIndex / ommxAppPrimitiveIndex), as for ray queries;
//      in layer mode (a RegistryBackend as RayTracingStageOptions::backend),
//      where the layer never partitions but owns the instance custom index,
//      reads of
//      gl_InstanceCustomIndexEXT return the application's instead
//      (ommxAppCustomIndexOf);
//   7. list the new globals in the entry points' interfaces and validate.
//
// Layer mode links the same helpers compiled over the layer's registry
// (ommx/registry.glsl) instead of the table buffer: no descriptor, the
// registry's address baked in, the module addressing PhysicalStorageBuffer64.
#include <spirv/unified1/spirv.h>
#include <spirv-tools/libspirv.hpp>

#include <cstdio>
#include <map>
#include <set>
#include <tuple>
#include <variant>

#include "helper_library.h"
#include "kOmmxRayTracingLibrary.h"
#include "kOmmxRayTracingLibraryRegistry.h"
#include "kOmmxSuppliedAnyHit.h"
#include "library_linker.h"
#include "module_builder.h"
#include "module_requirements.h"
#include "ommx/constants.h"
#include "ommx/passes/lower_ray_tracing.h"
#include "ommx/ray_flags_carrier.h"
#include "ommx/table_layout.h"
#include "ray_query_pass.h"
#include "spirv_module.h"
#include "table_binding.h"

namespace ommx {

using spirv::describe;
using spirv::Instruction;
using spirv::InstructionBuilder;
using spirv::Module;
using spirv::ModuleBuilder;

namespace {

// glsl/ommx/ray_tracing.glsl compiled over one backend, parsed and indexed.
struct BackendHelpers : spirv::LibraryGlobals {
  uint32_t anyHitOutcome = 0;        // ommxAnyHitOutcome(8 values)
  uint32_t intersectionOutcome = 0;  // ommxIntersectionOutcome(4 values)
  uint32_t appGeometryIndex = 0;     // ommxAppGeometryIndex(uint instance, int geometry)
  // ommxAppPrimitiveIndex(uint instance, int geometry, int primitive)
  uint32_t appPrimitiveIndex = 0;
  uint32_t traceRayFlags = 0;   // ommxTraceRayFlags(uint flags, bool micromapsEnabled)
  uint32_t appCustomIndex = 0;  // ommxAppCustomIndexOf(uint driverCustomIndex, uint instance)
};

}  // namespace

// A library that fails to load (a build defect) leaves `status` an error,
// which every lowerStage() (and so lowerPipeline) returns.
struct RayTracingLowering::Library : spirv::BackendLibraries<BackendHelpers> {};

namespace {

using InstIt = std::list<Instruction>::iterator;

constexpr uint32_t kVersion1_3 = 0x00010300u;
constexpr uint32_t kVersion1_4 = 0x00010400u;

Status refuse(const Instruction& inst, const std::string& what) {
  return Status::error("error: " + describe(inst) + ": " + what);
}

bool isRayTracingModel(uint32_t model) {
  return model >= SpvExecutionModelRayGenerationKHR && model <= SpvExecutionModelCallableKHR;
}

class StagePass {
 public:
  StagePass(Module& module, const RayTracingLowering::Library& library,
            const RayTracingStageOptions& options)
      : m_(module),
        builder_(module),
        layerMode_(std::holds_alternative<RegistryBackend>(options.backend)),
        library_(layerMode_ ? library.registry : library.tables),
        options_(options) {
    if (layerMode_) stats_.backend = std::get<RegistryBackend>(options.backend);
  }

  Result<RayTracingStageStats> run() {
    if (Status s = checkScope(); !s) return s;
    index();
    const bool helpers = needsHelpers();
    if (helpers) {
      if (!layerMode_)
        if (Status s = chooseTableBinding(); !s) return s;
      if (Status s = importHelpers(); !s) return s;
    }
    if (Status s = rewriteTraceRays(); !s) return s;
    if (Status s = rewriteIncomingFlagReads(); !s) return s;
    if (helpers) {
      // Before the prologues, whose own reads must stay the driver's.
      if (Status s = layerMode_ ? remapCustomIndices() : remapHitIndices(); !s) return s;
      for (const Instruction& ep : m_.entryPoints) {
        Status s;
        if (ep.executionModel() == SpvExecutionModelAnyHitKHR) s = addAnyHitPrologue(ep);
        if (ep.executionModel() == SpvExecutionModelIntersectionKHR)
          s = addIntersectionPrologue(ep);
        if (!s) return s;
      }
    }
    listInterfaceVariables();
    return stats_;
  }

 private:
  // ---- 2. Scope ------------------------------------------------------------
  Status checkScope() {
    bool rayTracing = false;
    for (const Instruction& ep : m_.entryPoints)
      rayTracing |= isRayTracingModel(ep.executionModel());
    if (!rayTracing && !m_.entryPoints.empty())
      return refuse(m_.entryPoints.front(),
                    "not a ray-tracing stage (lower other stages with the ray-query lowering)");
    for (const Instruction& c : m_.capabilities) {
      if (c.capability() == SpvCapabilityRayTracingMotionBlurNV)
        return refuse(c,
                      "ray-tracing motion blur (SPV_NV_ray_tracing_motion_blur) is not "
                      "supported: ommx cannot emulate micromaps for motion instances");
      if (c.capability() == SpvCapabilityRayTracingNV)
        return refuse(c, "SPV_NV_ray_tracing is not supported; use SPV_KHR_ray_tracing");
    }
    for (const Instruction& inst : m_.functions) {
      const uint32_t op = inst.opcode();
      if (op == SpvOpTraceRayMotionNV || op == SpvOpTraceNV)
        return refuse(inst, "only OpTraceRayKHR is supported");
      if (op >= SpvOpHitObjectRecordHitMotionNV && op <= SpvOpHitObjectIsHitNV)
        return refuse(inst,
                      "shader invocation reorder (hit objects) is not supported: their "
                      "traversal would bypass the micromap classification");
    }
    return {};
  }

  // ---- Indexing ------------------------------------------------------------
  void index() {
    for (const Instruction& a : m_.annotations)
      if (a.opcode() == SpvOpDecorate && a.decoration() == SpvDecorationBuiltIn)
        builtinOf_[a.decorationTarget()] = a.decorationLiteral(0);
    for (const Instruction& inst : m_.globals)
      if (inst.typeIndex) typeOf_[inst.resultId()] = inst.typeId();
    for (const Instruction& inst : m_.functions)
      if (inst.typeIndex) typeOf_[inst.resultId()] = inst.typeId();
    for (const Instruction& ep : m_.entryPoints) models_.insert(ep.executionModel());
  }

  // Whether any helper is called: the prologues, the traces of a pipeline
  // without micromaps (table mode: the tables say whether the driver must
  // return every candidate; the layer makes it return them all anyway) and
  // the hit reads each mode remaps.
  bool needsHelpers() const {
    bool traces = false;
    for (const Instruction& inst : m_.functions) traces |= inst.opcode() == SpvOpTraceRayKHR;
    const bool remapped = layerMode_
                              ? !hitBuiltinVariables({SpvBuiltInInstanceCustomIndexKHR}).empty()
                              : !hitIndexVariables().empty();
    return models_.count(SpvExecutionModelAnyHitKHR) ||
           (traces && !options_.micromapsEnabled && !layerMode_) ||
           models_.count(SpvExecutionModelIntersectionKHR) || remapped;
  }

  // Variables of BuiltIn RayGeometryIndexKHR / PrimitiveId in a module with a
  // hit stage (the only stages that have them).
  std::map<uint32_t, uint32_t> hitIndexVariables() const {
    return hitBuiltinVariables({SpvBuiltInRayGeometryIndexKHR, SpvBuiltInPrimitiveId});
  }

  // Variables of these builtins in a module with a hit stage (any-hit,
  // closest-hit, intersection: the stages that have a hit to describe).
  std::map<uint32_t, uint32_t> hitBuiltinVariables(std::initializer_list<uint32_t> builtins) const {
    std::map<uint32_t, uint32_t> out;
    const bool hitStage = models_.count(SpvExecutionModelAnyHitKHR) ||
                          models_.count(SpvExecutionModelClosestHitKHR) ||
                          models_.count(SpvExecutionModelIntersectionKHR);
    if (!hitStage) return out;
    for (const auto& [id, builtin] : builtinOf_)
      for (uint32_t b : builtins)
        if (builtin == b) out[id] = builtin;
    return out;
  }

  // ---- 3. OpTraceRayKHR ------------------------------------------------------
  // (flags & ~EMULATED) | (flags & EMULATED) << SHIFT: traversal sees no
  // emulated flag, the stages it runs can read them back.
  static uint32_t carry(uint32_t flags) {
    return (flags & ~OMMX_RAY_FLAGS_EMULATED) |
           ((flags & OMMX_RAY_FLAGS_EMULATED) << OMMX_RAY_CARRIER_SHIFT);
  }

  Status rewriteTraceRays() {
    InstIt entryLabel = m_.functions.end();
    for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
      if (it->opcode() == SpvOpFunction) entryLabel = m_.functions.end();
      if (it->opcode() == SpvOpLabel && entryLabel == m_.functions.end()) entryLabel = it;
      if (it->opcode() != SpvOpTraceRayKHR) continue;
      const uint32_t flags = it->words[2];
      const Instruction* constant = builder_.global(flags);
      if (!options_.micromapsEnabled && !layerMode_) {
        // The tables decide whether the driver must return every candidate.
        if (entryLabel == m_.functions.end()) return refuse(*it, "outside a function body");
        Site site{it, entryLabel};
        it->words[2] = callAt(site, traceRayFlags_, builder_.typeUint(),
                              {asUint(it, flags), builder_.constantBool(false)});
        for (const Instruction& ep : m_.entryPoints)
          interfaceOf_[ep.entryFunction()].push_back(table_);
      } else if (constant && constant->opcode() == SpvOpConstant) {
        it->words[2] = builder_.constantUint(carry(constant->words[3]));
      } else {
        const uint32_t t = builder_.typeUint();
        const uint32_t f = asUint(it, flags);
        const uint32_t kept = bitOp(it, SpvOpBitwiseAnd, t, f, ~OMMX_RAY_FLAGS_EMULATED);
        const uint32_t emulated = bitOp(it, SpvOpBitwiseAnd, t, f, OMMX_RAY_FLAGS_EMULATED);
        const uint32_t moved =
            bitOp(it, SpvOpShiftLeftLogical, t, emulated, OMMX_RAY_CARRIER_SHIFT);
        it->words[2] = op2(it, SpvOpBitwiseOr, t, kept, moved);
      }
      ++stats_.traceRaySites;
    }
    return {};
  }

  // ---- 4. IncomingRayFlagsKHR -------------------------------------------------
  Status rewriteIncomingFlagReads() {
    std::set<uint32_t> variables;
    for (const auto& [id, builtin] : builtinOf_)
      if (builtin == SpvBuiltInIncomingRayFlagsKHR) variables.insert(id);
    if (variables.empty()) return {};
    for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
      const Instruction& inst = *it;
      for (uint16_t i : inst.idOperands) {
        if (!variables.count(inst.words[i])) continue;
        if (inst.opcode() != SpvOpLoad)
          return refuse(inst, "IncomingRayFlagsKHR may only be loaded (ommx rewrites each load)");
      }
      if (inst.opcode() != SpvOpLoad || !variables.count(inst.words[3])) continue;
      // %r = OpLoad %t %v   ->   %raw = OpLoad %t %v
      //                          %r = (raw & ~CARRIER) ^ (raw & CARRIER) >> SHIFT
      // (XOR: a carried bit sets its flag, the ADDED_NO_OPAQUE mark clears the
      // NoOpaque ommx added)
      const uint32_t type = inst.typeId(), result = inst.resultId();
      const uint32_t raw = m_.takeId();
      it->words[2] = raw;
      InstIt next = std::next(it);
      const uint32_t kept = bitOp(next, SpvOpBitwiseAnd, type, raw, ~OMMX_RAY_CARRIER_MASK);
      const uint32_t carried = bitOp(next, SpvOpBitwiseAnd, type, raw, OMMX_RAY_CARRIER_MASK);
      const uint32_t back =
          bitOp(next, SpvOpShiftRightLogical, type, carried, OMMX_RAY_CARRIER_SHIFT);
      m_.functions.insert(
          next,
          InstructionBuilder(SpvOpBitwiseXor).type(type).result(result).id(kept).id(back).build());
      ++stats_.incomingFlagReads;
      it = std::prev(next);
    }
    return {};
  }

  // ---- Table binding and helpers ----------------------------------------------
  Status chooseTableBinding() {
    // The ray-query pass may have bound its own copy of the table already:
    // that one is the same buffer, not a collision.
    const auto& table = std::get<TableBackend>(options_.backend);
    auto chosen =
        spirv::chooseTableBinding(m_, builder_, table.set, table.binding, tableVariables());
    if (!chosen) return chosen.status();
    stats_.backend = TableBinding{chosen->first, chosen->second};
    stats_.tableBound = true;
    return {};
  }

  // Variables of the OmmxTables block type (named so by glsl/ommx/tables.glsl).
  std::set<uint32_t> tableVariables() const {
    std::set<uint32_t> blocks, out;
    for (const Instruction& d : m_.debug)
      if (d.opcode() == SpvOpName && d.literalString(2) == "OmmxTables") blocks.insert(d.words[1]);
    for (const Instruction& g : m_.globals)
      if (g.opcode() == SpvOpVariable) {
        const Instruction* p = builder_.global(g.typeId());
        if (p && p->opcode() == SpvOpTypePointer && blocks.count(p->pointeeType()))
          out.insert(g.resultId());
      }
    return out;
  }

  Status importHelpers() {
    spirv::LibraryLinker linker(builder_, library_.module);
    if (layerMode_) {
      // The registry's address words replace the library's spec constants;
      // only what layer mode calls is copied (it never partitions geometry,
      // and its traces need no helper).
      const uint64_t address = std::get<RegistryBackend>(options_.backend).address;
      const std::map<uint32_t, uint32_t> baked = {
          {library_.registryAddress[0], builder_.constantUint(uint32_t(address))},
          {library_.registryAddress[1], builder_.constantUint(uint32_t(address >> 32))}};
      const auto ids = linker.importFunctions(
          {library_.anyHitOutcome, library_.intersectionOutcome, library_.appCustomIndex}, baked);
      anyHitOutcome_ = ids[0];
      intersectionOutcome_ = ids[1];
      appCustomIndex_ = ids[2];
      recordParameterTypes(ids);
      // The device-address loads need PhysicalStorageBuffer64 addressing.
      return spirv::importRequirements(m_, library_.module);
    }
    const auto ids = linker.importFunctions(
        {library_.anyHitOutcome, library_.intersectionOutcome, library_.appGeometryIndex,
         library_.appPrimitiveIndex, library_.traceRayFlags},
        {});
    anyHitOutcome_ = ids[0];
    intersectionOutcome_ = ids[1];
    appGeometryIndex_ = ids[2];
    appPrimitiveIndex_ = ids[3];
    traceRayFlags_ = ids[4];
    table_ = linker.importedVariable(library_.tableVariable);
    const uint32_t table = table_;
    for (Instruction& a : m_.annotations)
      if (a.opcode() == SpvOpDecorate && a.decorationTarget() == table) {
        const auto& bound = std::get<TableBinding>(stats_.backend);
        if (a.decoration() == SpvDecorationDescriptorSet) a.words[3] = bound.set;
        if (a.decoration() == SpvDecorationBinding) a.words[3] = bound.binding;
      }
    if (m_.version < kVersion1_3) requireExtension("SPV_KHR_storage_buffer_storage_class");
    recordParameterTypes(ids);
    return {};
  }

  // The helpers' parameters: glslang passes each by pointer to a Function
  // variable of its type.
  void recordParameterTypes(const std::vector<uint32_t>& ids) {
    for (uint32_t fn : ids) {
      std::vector<uint32_t>& params = parameterTypes_[fn];
      bool in = false;
      for (const Instruction& inst : m_.functions) {
        if (inst.opcode() == SpvOpFunction) in = inst.resultId() == fn;
        if (in && inst.opcode() == SpvOpFunctionParameter) params.push_back(inst.typeId());
      }
    }
  }

  void requireExtension(const std::string& name) {
    for (const Instruction& e : m_.extensions)
      if (e.literalString(1) == name) return;
    m_.extensions.push_back(InstructionBuilder(SpvOpExtension).string(name).build());
  }

  // ---- 6a. The application's geometry and primitive indices ------------------
  //
  //   %r = OpLoad %int %gl_PrimitiveID  ->  %p = OpLoad %int %gl_PrimitiveID
  //                                         %r = ommxAppPrimitiveIndex(gl_InstanceID,
  //                                                                    gl_GeometryIndexEXT, %p)
  //
  // (likewise ommxAppGeometryIndex). Costs the instance record's flags word
  // where nothing is partitioned. Runs before the prologues, whose own reads
  // must stay the driver's.
  Status remapHitIndices() {
    const std::map<uint32_t, uint32_t> variables = hitIndexVariables();
    if (variables.empty()) return {};
    std::set<uint32_t> ids;
    for (const auto& [id, builtin] : variables) ids.insert(id);
    if (Status s =
            spirv::refuseOpaqueUses(m_, ids, "a hit index variable whose loads ommx rewrites");
        !s)
      return s;
    const uint32_t u = builder_.typeUint();
    const uint32_t i32 = builder_.findOrAdd(
        InstructionBuilder(SpvOpTypeInt).result(0).literal(32).literal(1).build());
    InstIt entryLabel = m_.functions.end();
    for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
      if (it->opcode() == SpvOpFunction) entryLabel = m_.functions.end();
      if (it->opcode() == SpvOpLabel && entryLabel == m_.functions.end()) entryLabel = it;
      if (it->opcode() != SpvOpLoad || !variables.count(it->words[3])) continue;
      if (entryLabel == m_.functions.end()) return refuse(*it, "a load outside a function body");
      const uint32_t builtin = variables.at(it->words[3]);
      const uint32_t type = it->typeId(), result = it->resultId();
      const uint32_t raw = m_.takeId();
      it->words[2] = raw;
      const InstIt next = std::next(it);
      Site site{next, entryLabel};
      std::vector<uint32_t> args = {loadInput(site, SpvBuiltInInstanceId, u)};
      const uint32_t geometry = builtin == SpvBuiltInPrimitiveId
                                    ? loadInput(site, SpvBuiltInRayGeometryIndexKHR, i32)
                                    : convert(site, raw, type, i32);
      args.push_back(geometry);
      if (builtin == SpvBuiltInPrimitiveId) args.push_back(convert(site, raw, type, i32));
      const uint32_t helper =
          builtin == SpvBuiltInPrimitiveId ? appPrimitiveIndex_ : appGeometryIndex_;
      const uint32_t value = callAt(site, helper, i32, args);
      if (type == i32) {
        m_.functions.insert(
            next, InstructionBuilder(SpvOpCopyObject).type(type).result(result).id(value).build());
      } else {
        m_.functions.insert(
            next, InstructionBuilder(SpvOpBitcast).type(type).result(result).id(value).build());
      }
      it = std::prev(next);
      ++stats_.hitIndexReads;
    }
    return {};
  }

  // ---- 6a. The application's instance custom index (layer mode) ---------------
  //
  //   %r = OpLoad %int %gl_InstanceCustomIndexEXT  ->  %s = OpLoad %int %gl_InstanceCustomIndexEXT
  //                                                   %r = ommxAppCustomIndexOf(%s, gl_InstanceID)
  //
  // The driver's value is the layer's TLAS slot; the instance record holds
  // the application's. Only loads are rewritten, so any other use of the
  // variable (which would read the slot) is refused.
  Status remapCustomIndices() {
    const std::map<uint32_t, uint32_t> variables =
        hitBuiltinVariables({SpvBuiltInInstanceCustomIndexKHR});
    if (variables.empty()) return {};
    const uint32_t u = builder_.typeUint();
    InstIt entryLabel = m_.functions.end();
    for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
      if (it->opcode() == SpvOpFunction) entryLabel = m_.functions.end();
      if (it->opcode() == SpvOpLabel && entryLabel == m_.functions.end()) entryLabel = it;
      for (uint16_t i : it->idOperands)
        if (variables.count(it->words[i]) && it->opcode() != SpvOpLoad)
          return refuse(*it,
                        "InstanceCustomIndexKHR may only be loaded (in layer mode ommx rewrites "
                        "each load to return the application's custom index)");
      if (it->opcode() != SpvOpLoad || !variables.count(it->words[3])) continue;
      if (entryLabel == m_.functions.end()) return refuse(*it, "a load outside a function body");
      const uint32_t type = it->typeId(), result = it->resultId();
      const uint32_t raw = m_.takeId();
      it->words[2] = raw;
      const InstIt next = std::next(it);
      Site site{next, entryLabel};
      const uint32_t slot = convert(site, raw, type, u);
      const uint32_t instance = loadInput(site, SpvBuiltInInstanceId, u);
      const uint32_t value = callAt(site, appCustomIndex_, u, {slot, instance});
      m_.functions.insert(next, InstructionBuilder(type == u ? SpvOpCopyObject : SpvOpBitcast)
                                    .type(type)
                                    .result(result)
                                    .id(value)
                                    .build());
      it = std::prev(next);
      ++stats_.customIndexReads;
    }
    return {};
  }

  // Where code goes before `at`, in the function whose first block is `entry`.
  struct Site {
    InstIt at;
    InstIt entry;
  };

  uint32_t convert(Site& s, uint32_t value, uint32_t from, uint32_t to) {
    if (from == to) return value;
    const uint32_t id = m_.takeId();
    m_.functions.insert(s.at,
                        InstructionBuilder(SpvOpBitcast).type(to).result(id).id(value).build());
    return id;
  }

  // A builtin's value as `type` at an arbitrary site; declares the variable
  // (listed by every hit entry point) if the module has none.
  uint32_t loadInput(Site& s, uint32_t builtin, uint32_t type) {
    uint32_t var = builtinVariable(builtin, type);
    const Instruction* ptr = builder_.global(builder_.global(var)->typeId());
    const uint32_t loaded = m_.takeId();
    m_.functions.insert(
        s.at,
        InstructionBuilder(SpvOpLoad).type(ptr->pointeeType()).result(loaded).id(var).build());
    for (const Instruction& ep : m_.entryPoints)
      if (ep.executionModel() == SpvExecutionModelAnyHitKHR ||
          ep.executionModel() == SpvExecutionModelClosestHitKHR ||
          ep.executionModel() == SpvExecutionModelIntersectionKHR) {
        interfaceOf_[ep.entryFunction()].push_back(var);
        if (table_) interfaceOf_[ep.entryFunction()].push_back(table_);
      }
    return convert(s, loaded, ptr->pointeeType(), type);
  }

  // A call of an imported helper before `at`, with value arguments staged in
  // Function variables (declared after `entry`, the entry block's OpLabel), as
  // glslang's calling convention wants.
  uint32_t stagedCall(InstIt at, InstIt entry, uint32_t helper, uint32_t resultType,
                      const std::vector<uint32_t>& args) {
    const std::vector<uint32_t>& params = parameterTypes_.at(helper);
    InstructionBuilder c(SpvOpFunctionCall);
    const uint32_t result = m_.takeId();
    c.type(resultType).result(result).id(helper);
    for (size_t i = 0; i < args.size(); ++i) {
      const uint32_t var = m_.takeId();
      m_.functions.insert(std::next(entry), InstructionBuilder(SpvOpVariable)
                                                .type(params[i])
                                                .result(var)
                                                .literal(SpvStorageClassFunction)
                                                .build());
      m_.functions.insert(at, InstructionBuilder(SpvOpStore).id(var).id(args[i]).build());
      c.id(var);
    }
    m_.functions.insert(at, c.build());
    return result;
  }

  uint32_t callAt(Site& s, uint32_t helper, uint32_t resultType,
                  const std::vector<uint32_t>& args) {
    return stagedCall(s.at, s.entry, helper, resultType, args);
  }

  // The module's variable of `builtin`, or a new Input variable of `type`.
  uint32_t builtinVariable(uint32_t builtin, uint32_t type) {
    for (const auto& [id, b] : builtinOf_) {
      const Instruction* v = b == builtin ? builder_.global(id) : nullptr;
      const Instruction* ptr =
          v && v->opcode() == SpvOpVariable ? builder_.global(v->typeId()) : nullptr;
      if (ptr && ptr->opcode() == SpvOpTypePointer) return id;
    }
    const uint32_t var =
        builder_.addUnique(InstructionBuilder(SpvOpVariable)
                               .type(builder_.typePointer(SpvStorageClassInput, type))
                               .result(0)
                               .literal(SpvStorageClassInput)
                               .build());
    m_.annotations.push_back(InstructionBuilder(SpvOpDecorate)
                                 .id(var)
                                 .literal(SpvDecorationBuiltIn)
                                 .literal(builtin)
                                 .build());
    builtinOf_[var] = builtin;
    return var;
  }

  // ---- 5. Any-hit prologue ------------------------------------------------------
  //
  //   %entry: (the function's variables, moved here)
  //           %o = ommxAnyHitOutcome(customIndex, instance, geometry, primitive, bary, hitKind,
  //                                  incoming, enabled)
  //           OpSelectionMerge %body None
  //           OpSwitch %o %body IGNORED %drop CULLED %drop OPAQUE %accept
  //   %drop:  OpIgnoreIntersectionKHR
  //   %accept: OpReturn                ; accepted without the application's code
  //   %body:  the application's any-hit
  Status addAnyHitPrologue(const Instruction& ep) {
    const InstIt label = firstLabel(ep.entryFunction());
    if (label == m_.functions.end()) return refuse(ep, "the entry point names no function body");
    // The barycentrics only choose a micro-triangle: without micromaps, or
    // in a stage only procedural groups run, ommxAnyHitOutcome never reads
    // them (it does for triangle hit kinds only), so the attribute stays
    // untouched and whatever type it has.
    const bool readsBarycentrics = options_.micromapsEnabled && options_.triangleHits;
    const uint32_t bary = readsBarycentrics ? hitAttributeBarycentrics() : 0;
    if (readsBarycentrics && !bary) return hitAttributeError_;
    Prologue p = beginPrologue(label);
    p.interface = &interfaceOf_[ep.entryFunction()];
    if (table_) p.interface->push_back(table_);  // layer mode binds none
    if (bary) p.interface->push_back(bary);
    const uint32_t u = builder_.typeUint();
    std::vector<uint32_t> args = {loadBuiltin(p, SpvBuiltInInstanceCustomIndexKHR, u),
                                  loadBuiltin(p, SpvBuiltInInstanceId, u),
                                  loadBuiltin(p, SpvBuiltInRayGeometryIndexKHR, u),
                                  loadBuiltin(p, SpvBuiltInPrimitiveId, u),
                                  bary ? loadHitAttribute(p, bary) : unusedBarycentrics(),
                                  loadBuiltin(p, SpvBuiltInHitKindKHR, u),
                                  loadBuiltin(p, SpvBuiltInIncomingRayFlagsKHR, u),
                                  builder_.constantBool(options_.micromapsEnabled)};
    const uint32_t outcome = call(p, anyHitOutcome_, args);
    const uint32_t drop = m_.takeId(), accept = m_.takeId();
    emit(p,
         InstructionBuilder(SpvOpSelectionMerge).id(p.body).literal(SpvSelectionControlMaskNone));
    emit(p, InstructionBuilder(SpvOpSwitch)
                .id(outcome)
                .id(p.body)
                .literal(OMMX_OUTCOME_IGNORED)
                .id(drop)
                .literal(OMMX_OUTCOME_CULLED)
                .id(drop)
                .literal(OMMX_OUTCOME_OPAQUE)
                .id(accept));
    emit(p, InstructionBuilder(SpvOpLabel).result(drop));
    emit(p, InstructionBuilder(SpvOpIgnoreIntersectionKHR));
    emit(p, InstructionBuilder(SpvOpLabel).result(accept));
    emit(p, InstructionBuilder(SpvOpReturn));
    ++stats_.anyHitPrologues;
    return {};
  }

  // ---- 6. Intersection prologue ---------------------------------------------------
  //
  //   %entry: %o = ommxIntersectionOutcome(customIndex, instance, geometry, incoming)
  //           OpSelectionMerge %body None
  //           OpBranchConditional (%o == CULLED) %culled %body
  //   %culled: OpReturn                ; natively the shader would not run
  Status addIntersectionPrologue(const Instruction& ep) {
    const InstIt label = firstLabel(ep.entryFunction());
    if (label == m_.functions.end()) return refuse(ep, "the entry point names no function body");
    Prologue p = beginPrologue(label);
    p.interface = &interfaceOf_[ep.entryFunction()];
    if (table_) p.interface->push_back(table_);  // layer mode binds none
    const uint32_t u = builder_.typeUint();
    std::vector<uint32_t> args = {loadBuiltin(p, SpvBuiltInInstanceCustomIndexKHR, u),
                                  loadBuiltin(p, SpvBuiltInInstanceId, u),
                                  loadBuiltin(p, SpvBuiltInRayGeometryIndexKHR, u),
                                  loadBuiltin(p, SpvBuiltInIncomingRayFlagsKHR, u)};
    const uint32_t outcome = call(p, intersectionOutcome_, args);
    const uint32_t culled = m_.takeId(), isCulled = m_.takeId();
    emit(p, InstructionBuilder(SpvOpIEqual)
                .type(builder_.typeBool())
                .result(isCulled)
                .id(outcome)
                .id(builder_.constantUint(OMMX_OUTCOME_CULLED)));
    emit(p,
         InstructionBuilder(SpvOpSelectionMerge).id(p.body).literal(SpvSelectionControlMaskNone));
    emit(p, InstructionBuilder(SpvOpBranchConditional).id(isCulled).id(culled).id(p.body));
    emit(p, InstructionBuilder(SpvOpLabel).result(culled));
    emit(p, InstructionBuilder(SpvOpReturn));
    ++stats_.intersectionPrologues;
    return {};
  }

  // A new entry block placed before the function's first block, which becomes
  // the prologue's merge block (it had no predecessors, so no OpPhi).
  struct Prologue {
    InstIt at;     // insertion point: the old first block's OpLabel
    InstIt entry;  // the new entry block's OpLabel; Function variables go after it
    uint32_t body = 0;
    std::vector<uint32_t>* interface = nullptr;  // globals the entry point must list
  };

  // The function's first OpLabel, or end() when the entry point names no
  // function with a body (a malformed module; the pass must not walk off).
  InstIt firstLabel(uint32_t function) {
    InstIt it = m_.functions.begin();
    while (it != m_.functions.end() &&
           !(it->opcode() == SpvOpFunction && it->resultId() == function))
      ++it;
    while (it != m_.functions.end() && it->opcode() != SpvOpLabel) {
      if (it->opcode() == SpvOpFunctionEnd) return m_.functions.end();
      ++it;
    }
    return it;
  }

  Prologue beginPrologue(InstIt label) {
    Prologue p;
    p.body = label->resultId();
    p.at = label;
    const InstIt entry =
        m_.functions.insert(label, InstructionBuilder(SpvOpLabel).result(m_.takeId()).build());
    // OpVariable must open the entry block: move the function's there.
    InstIt it = std::next(label);
    while (it != m_.functions.end() && (it->opcode() == SpvOpVariable ||
                                        it->opcode() == SpvOpLine || it->opcode() == SpvOpNoLine)) {
      InstIt next = std::next(it);
      m_.functions.splice(label, m_.functions, it);
      it = next;
    }
    p.entry = entry;
    return p;
  }

  void emit(Prologue& p, InstructionBuilder b) { m_.functions.insert(p.at, b.build()); }

  // The uint value of a builtin input, declaring the variable if the module
  // has none.
  uint32_t loadBuiltin(Prologue& p, uint32_t builtin, uint32_t uintType) {
    const uint32_t var = builtinVariable(builtin, uintType);
    const uint32_t type = builder_.global(builder_.global(var)->typeId())->pointeeType();
    // Listed by this entry point only: a builtin of one stage in another
    // stage's interface would be invalid.
    p.interface->push_back(var);
    const uint32_t loaded = m_.takeId();
    emit(p, InstructionBuilder(SpvOpLoad).type(type).result(loaded).id(var));
    if (type == uintType) return loaded;
    const uint32_t cast = m_.takeId();
    emit(p, InstructionBuilder(SpvOpBitcast).type(uintType).result(cast).id(loaded));
    return cast;
  }

  // The module's hit attribute variable, or a new vec2 one; 0 with
  // hitAttributeError_ set when the barycentrics cannot be read from it.
  //
  // For a triangle hit the driver fills the attribute's first eight bytes
  // with the barycentrics, whatever type the shader declares, so the
  // prologue reads the first two 32-bit scalars of the type
  // (barycentricScalars): a vector of two or more (vec2, vec3 as the CTS
  // and many samples declare, vec4, ivec2...), an array of them, a struct or
  // matrix that begins with one, or a struct whose first two members are
  // 32-bit scalars (HLSL's BuiltInTriangleIntersectionAttributes, a struct of
  // two floats); integers are reinterpreted as floats, as the driver's bits
  // are. A lone 32-bit scalar (float, int, uint) holds only the first: the
  // variable becomes a vec2 and the application's loads and stores use its
  // .x, which is what the scalar held natively (the first barycentric for a
  // triangle, the intersection shader's value for an AABB). That keeps the
  // application working where refusing would fail a pipeline the driver
  // accepts. Types whose second scalar's offset depends on a layout the
  // driver chooses (e.g. struct { float; vec3 }) or that hold no 32-bit
  // scalar first (bool, 16- and 64-bit types, a struct of one scalar) are
  // refused, naming the type.
  uint32_t hitAttributeBarycentrics() {
    if (hitAttribute_) return hitAttribute_;
    const uint32_t f =
        builder_.findOrAdd(InstructionBuilder(SpvOpTypeFloat).result(0).literal(32).build());
    float_ = f;
    vec2_ =
        builder_.findOrAdd(InstructionBuilder(SpvOpTypeVector).result(0).id(f).literal(2).build());
    for (InstIt g = m_.globals.begin(); g != m_.globals.end(); ++g) {
      if (g->opcode() != SpvOpVariable || g->storageClass() != SpvStorageClassHitAttributeKHR)
        continue;
      const Instruction* ptr = builder_.global(g->typeId());
      const uint32_t type = ptr && ptr->opcode() == SpvOpTypePointer ? ptr->pointeeType() : 0;
      hitAttributeScalars_.clear();
      barycentricScalars(type, 2, {}, hitAttributeScalars_);
      if (hitAttributeScalars_.size() == 1 && hitAttributeScalars_[0].indices.empty()) {
        if (Status s = widenHitAttribute(g, type); !s) {
          hitAttributeError_ = s;
          return 0;
        }
      } else if (hitAttributeScalars_.size() != 2) {
        hitAttributeError_ = refuse(
            *g, "the any-hit shader's hit attribute (type %" + std::to_string(type) +
                    ") does not begin with two 32-bit scalars, nor is it one: ommx reads the "
                    "triangle barycentrics from its first eight bytes (declare it as a vec2, a "
                    "vec3 or a struct that begins with a vec2)");
        return 0;
      }
      stats_.barycentricsRead = true;
      return hitAttribute_ = g->resultId();
    }
    const uint32_t ptr = builder_.typePointer(SpvStorageClassHitAttributeKHR, vec2_);
    hitAttribute_ = builder_.addUnique(InstructionBuilder(SpvOpVariable)
                                           .type(ptr)
                                           .result(0)
                                           .literal(SpvStorageClassHitAttributeKHR)
                                           .build());
    hitAttributeScalars_ = {{{0}, f}, {{1}, f}};
    stats_.barycentricsRead = true;
    return hitAttribute_;
  }

  // A 32-bit scalar of the attribute: the access chain indices to it and its type.
  struct AttributeScalar {
    std::vector<uint32_t> indices;  // literal member/element indices
    uint32_t type = 0;              // OpTypeFloat 32 or OpTypeInt 32
  };

  bool isScalar32(const Instruction* t) const {
    return t && (t->opcode() == SpvOpTypeFloat || t->opcode() == SpvOpTypeInt) && t->words[2] == 32;
  }

  // Up to `need` leading 32-bit scalars of `type`, the first at offset 0 and
  // each next one 4 bytes on, under any layout the driver may give the
  // attribute: a member after the first is taken only when the first is a
  // single scalar and the member is one too (so nothing can pad between).
  void barycentricScalars(uint32_t type, size_t need, std::vector<uint32_t> prefix,
                          std::vector<AttributeScalar>& out) const {
    const Instruction* t = builder_.global(type);
    if (!t || need == 0) return;
    auto at = [&](uint32_t i) {
      std::vector<uint32_t> p = prefix;
      p.push_back(i);
      return p;
    };
    switch (t->opcode()) {
      case SpvOpTypeFloat:
      case SpvOpTypeInt:
        if (isScalar32(t)) out.push_back({prefix, type});
        return;
      case SpvOpTypeVector:
        if (isScalar32(builder_.global(t->words[2])))
          for (uint32_t i = 0; i < t->words[3] && i < need; ++i)
            out.push_back({at(i), t->words[2]});
        return;
      case SpvOpTypeMatrix:
        barycentricScalars(t->words[2], need, at(0), out);
        return;
      case SpvOpTypeArray: {
        const Instruction* length = builder_.global(t->words[3]);
        if (!length || length->opcode() != SpvOpConstant) return;  // spec-sized: unknown
        const uint32_t count = length->words[3];
        if (isScalar32(builder_.global(t->words[2]))) {
          for (uint32_t i = 0; i < count && i < need; ++i) out.push_back({at(i), t->words[2]});
        } else if (count > 0) {
          barycentricScalars(t->words[2], need, at(0), out);
        }
        return;
      }
      case SpvOpTypeStruct: {
        if (t->words.size() < 3) return;
        const size_t before = out.size();
        barycentricScalars(t->words[2], need, at(0), out);
        const size_t got = out.size() - before;
        if (got == 1 && got < need && t->words.size() >= 4 &&
            isScalar32(builder_.global(t->words[2])) && isScalar32(builder_.global(t->words[3])))
          out.push_back({at(1), t->words[3]});
        return;
      }
      default:
        return;
    }
  }

  // A hit attribute of one 32-bit scalar becomes a vec2 whose .x it is:
  //   %v = OpVariable %ptr_HitAttribute_T HitAttributeKHR     -> ... %ptr_HitAttribute_v2float
  //   %r = OpLoad %T %v        ->  %c = OpAccessChain %ptr_float %v %uint_0
  //                                %r = OpLoad %float %c   (int: a float load, then OpBitcast)
  //   OpStore %v %x            ->  (likewise, the value bitcast to float first for an int)
  // Any other use of the variable is refused.
  Status widenHitAttribute(InstIt var, uint32_t type) {
    const uint32_t id = var->resultId();
    for (const Instruction& inst : m_.functions)
      for (uint16_t i : inst.idOperands)
        if (inst.words[i] == id && !(inst.opcode() == SpvOpLoad && i == 3) &&
            !(inst.opcode() == SpvOpStore && i == 1))
          return refuse(inst,
                        "the any-hit shader's hit attribute is a single 32-bit scalar, which ommx "
                        "widens to a vec2 for the triangle barycentrics; it can only follow loads "
                        "and stores of it");
    const uint32_t floatPtr = builder_.typePointer(SpvStorageClassHitAttributeKHR, float_);
    const uint32_t vecPtr = builder_.typePointer(SpvStorageClassHitAttributeKHR, vec2_);
    const uint32_t zero = builder_.constantUint(0);
    var->words[1] = vecPtr;
    typeOf_[id] = vecPtr;
    // The variable now names a type declared after it: move it to the end.
    m_.globals.splice(m_.globals.end(), m_.globals, var);
    const bool isFloat = type == float_;
    for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
      const bool load = it->opcode() == SpvOpLoad && it->words[3] == id;
      const bool store = it->opcode() == SpvOpStore && it->words[1] == id;
      if (!load && !store) continue;
      const uint32_t chain = m_.takeId();
      m_.functions.insert(it, InstructionBuilder(SpvOpAccessChain)
                                  .type(floatPtr)
                                  .result(chain)
                                  .id(id)
                                  .id(zero)
                                  .build());
      if (load) {
        it->words[3] = chain;
        if (isFloat) continue;
        const uint32_t result = it->resultId(), loaded = m_.takeId();
        it->words[1] = float_;
        it->words[2] = loaded;
        it = m_.functions.insert(
            std::next(it),
            InstructionBuilder(SpvOpBitcast).type(type).result(result).id(loaded).build());
      } else {
        it->words[1] = chain;
        if (isFloat) continue;
        const uint32_t cast = m_.takeId();
        m_.functions.insert(
            it,
            InstructionBuilder(SpvOpBitcast).type(float_).result(cast).id(it->words[2]).build());
        it->words[2] = cast;
      }
    }
    hitAttributeScalars_ = {{{0}, float_}, {{1}, float_}};
    stats_.hitAttributeWidened = true;
    return {};
  }

  // The constant the prologue passes where the barycentrics are not read.
  uint32_t unusedBarycentrics() {
    const uint32_t f =
        builder_.findOrAdd(InstructionBuilder(SpvOpTypeFloat).result(0).literal(32).build());
    const uint32_t v2 =
        builder_.findOrAdd(InstructionBuilder(SpvOpTypeVector).result(0).id(f).literal(2).build());
    return builder_.findOrAdd(InstructionBuilder(SpvOpConstantNull).type(v2).result(0).build());
  }

  // The barycentrics, as a vec2, from the hit attribute variable.
  uint32_t loadHitAttribute(Prologue& p, uint32_t var) {
    std::vector<uint32_t> values;
    for (const AttributeScalar& s : hitAttributeScalars_) {
      uint32_t pointer = var;
      if (!s.indices.empty()) {
        InstructionBuilder chain(SpvOpAccessChain);
        pointer = m_.takeId();
        chain.type(builder_.typePointer(SpvStorageClassHitAttributeKHR, s.type))
            .result(pointer)
            .id(var);
        for (uint32_t i : s.indices) chain.id(builder_.constantUint(i));
        emit(p, std::move(chain));
      }
      uint32_t value = m_.takeId();
      emit(p, InstructionBuilder(SpvOpLoad).type(s.type).result(value).id(pointer));
      if (s.type != float_) {
        const uint32_t cast = m_.takeId();
        emit(p, InstructionBuilder(SpvOpBitcast).type(float_).result(cast).id(value));
        value = cast;
      }
      values.push_back(value);
    }
    const uint32_t loaded = m_.takeId();
    emit(p, InstructionBuilder(SpvOpCompositeConstruct)
                .type(vec2_)
                .result(loaded)
                .id(values[0])
                .id(values[1]));
    return loaded;
  }

  // A call of an imported helper returning a uint, in the prologue.
  uint32_t call(Prologue& p, uint32_t helper, const std::vector<uint32_t>& args) {
    return stagedCall(p.at, p.entry, helper, builder_.typeUint(), args);
  }

  // ---- Small instruction helpers -----------------------------------------------
  uint32_t asUint(InstIt before, uint32_t value) {
    const uint32_t u = builder_.typeUint();
    if (typeOf_[value] == u) return value;
    const uint32_t id = m_.takeId();
    m_.functions.insert(before,
                        InstructionBuilder(SpvOpBitcast).type(u).result(id).id(value).build());
    return id;
  }

  uint32_t bitOp(InstIt before, uint32_t op, uint32_t type, uint32_t a, uint32_t literal) {
    return op2(before, op, type, a, builder_.constantUint(literal));
  }

  uint32_t op2(InstIt before, uint32_t op, uint32_t type, uint32_t a, uint32_t b) {
    const uint32_t id = m_.takeId();
    m_.functions.insert(before, InstructionBuilder(op).type(type).result(id).id(a).id(b).build());
    typeOf_[id] = type;
    return id;
  }

  // ---- 7. Interfaces -------------------------------------------------------------
  void listInterfaceVariables() {
    // From SPIR-V 1.4 an entry point lists every global it uses; before, only
    // its Input and Output variables.
    for (Instruction& ep : m_.entryPoints) {
      auto adds = interfaceOf_.find(ep.entryFunction());
      if (adds == interfaceOf_.end()) continue;
      for (uint32_t g : adds->second) {
        if (!g) continue;
        const Instruction* v = builder_.global(g);
        const bool io = v && v->storageClass() == SpvStorageClassInput;
        if (m_.version >= kVersion1_4 || io) ep.addInterfaceId(g);
      }
    }
  }

  Module& m_;
  ModuleBuilder builder_;
  const bool layerMode_;
  const BackendHelpers& library_;
  const RayTracingStageOptions& options_;
  RayTracingStageStats stats_;
  std::set<uint32_t> models_;
  std::map<uint32_t, uint32_t> builtinOf_;  // variable -> BuiltIn
  std::map<uint32_t, uint32_t> typeOf_;
  std::map<uint32_t, std::vector<uint32_t>> parameterTypes_;
  uint32_t anyHitOutcome_ = 0, intersectionOutcome_ = 0;
  uint32_t appGeometryIndex_ = 0, appPrimitiveIndex_ = 0, traceRayFlags_ = 0, appCustomIndex_ = 0;
  uint32_t hitAttribute_ = 0, vec2_ = 0, float_ = 0;
  // Where the barycentrics are in the hit attribute (hitAttributeBarycentrics).
  std::vector<AttributeScalar> hitAttributeScalars_;
  Status hitAttributeError_;
  uint32_t table_ = 0;
  std::map<uint32_t, std::vector<uint32_t>> interfaceOf_;  // entry function -> globals to list
};

// One backend's helper library, indexed (spirv::loadLibrary).
Result<BackendHelpers> loadBackend(std::span<const uint32_t> spirv, spirv::Backend backend,
                                   const char* name) {
  spirv::LibraryRequest request;
  request.name = name;
  request.backend = backend;
  request.functions = {"ommxAnyHitOutcome",     "ommxIntersectionOutcome", "ommxAppGeometryIndex",
                       "ommxAppPrimitiveIndex", "ommxTraceRayFlags",       "ommxAppCustomIndexOf"};
  Result<spirv::LoadedLibrary> loaded = spirv::loadLibrary(spirv, request);
  if (!loaded) return loaded.status();
  BackendHelpers lib;
  auto& f = loaded->functions;
  lib.anyHitOutcome = f["ommxAnyHitOutcome"];
  lib.intersectionOutcome = f["ommxIntersectionOutcome"];
  lib.appGeometryIndex = f["ommxAppGeometryIndex"];
  lib.appPrimitiveIndex = f["ommxAppPrimitiveIndex"];
  lib.traceRayFlags = f["ommxTraceRayFlags"];
  lib.appCustomIndex = f["ommxAppCustomIndexOf"];
  static_cast<spirv::LibraryGlobals&>(lib) =
      std::move(static_cast<spirv::LibraryGlobals&>(*loaded));
  return lib;
}

}  // namespace

RayTracingLowering::RayTracingLowering()
    : library_(std::make_unique<Library>(Library{spirv::loadBackendLibraries(
          &loadBackend, kOmmxRayTracingLibrary, "kOmmxRayTracingLibrary (ray tracing, table mode)",
          kOmmxRayTracingLibraryRegistry,
          "kOmmxRayTracingLibraryRegistry (ray tracing, layer mode)")})) {}

RayTracingLowering::~RayTracingLowering() = default;

Result<RayTracingStageResult> RayTracingLowering::lowerStage(
    std::span<const uint32_t> spirv, const RayTracingStageOptions& options) const {
  if (!library_->status) return library_->status;
  if (Status s = spirv::checkBackend("RayTracingStageOptions", options.backend); !s) return s;
  if (!rayQueries_.library_->status) return rayQueries_.library_->status;
  Result<Module> module = spirv::parseModule(spirv);
  if (!module) return module.status();
  // 1. Ray queries (and the extension's declarations) first, in the same
  // mode, on the same module.
  LoweringOptions rq;
  rq.backend = options.backend;
  rq.semantics = options.rayQuerySemantics;
  rq.rayTracingStage = true;
  Result<LoweringStats> queries = lowerRayQueriesInPlace(*rayQueries_.library_, *module, rq);
  if (!queries) return queries.status();
  StagePass pass(*module, *library_, options);
  Result<RayTracingStageStats> stats = pass.run();
  if (!stats) return stats.status();
  RayTracingStageResult out;
  out.spirv = module->serialize();
  out.stats = *stats;
  out.stats.rayQueries = *queries;
  if (queries->tableBound && !out.stats.tableBound) {
    out.stats.tableBound = true;
    out.stats.backend = queries->backend;
  }
  if (Status s = validateLowering(spirv, out.spirv, options.validation,
                                  "the lowered ray-tracing stage", out.notes);
      !s)
    return s;
  return out;
}

Result<RayTracingStageResult> RayTracingLowering::suppliedAnyHit(
    const RayTracingStageOptions& options) const {
  return lowerStage(kOmmxSuppliedAnyHit, options);
}

}  // namespace ommx
