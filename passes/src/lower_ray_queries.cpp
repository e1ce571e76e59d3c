// The lowering pass. It reads top-down as the transformation:
//
//   1. refuse what belongs to the ray-tracing lowering (any-hit shaders,
//      OpTraceRayKHR with 0x400) unless it drives this pass;
//   2. decide EXT or KHR semantics and, per entry point, whether micromaps apply;
//   3. remove the extension's capabilities, extension strings and mode;
//   4. give every ray-query object a "shadow": a uint holding the ray flags
//      the application passed (variables, array elements, function
//      parameters and the arguments that feed them);
//   5. link the GLSL helpers (glsl/ommx/ray_query.glsl) into the module:
//      table mode binds the table buffer they read; layer mode (a
//      RegistryBackend as LoweringOptions::backend) bakes the registry's
//      address in and makes the module address PhysicalStorageBuffer64;
//   6. rewrite the ray-query instructions:
//        Initialize        store the flags in the shadow, give the driver
//                          the flags without OpaqueKHR, CullNoOpaqueKHR and
//                          ForceOpacityMicromap2State (where micromaps may
//                          not apply: ommxDriverRayFlags(flags, enabled))
//        Proceed           the condition of the application's loop: kept,
//                          followed by ommxFilterCandidate(q, flags,
//                          micromapsEnabled), whose false goes round the
//                          loop again; any other proceed:
//                          ommxRayQueryProceed(q, flags, micromapsEnabled)
//        GetRayFlags       the shadow
//        CandidateAABBOpaque ommxCandidateAabbOpaque(q, flags)
//        GeometryIndex, PrimitiveIndex
//                          ommx{Candidate,Committed}...(q): the application's
//                          values where the runtime partitioned geometry
//                          (table mode)
//        InstanceCustomIndex ommx{Candidate,Committed}CustomIndex(q): the
//                          application's, from the registry (layer mode)
//   7. list the new globals in the entry points' interfaces and validate.
#include "ommx/passes/lower_ray_queries.h"

#include <spirv/unified1/spirv.h>
#include <spirv-tools/libspirv.hpp>

#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <tuple>
#include <variant>

#include "control_flow.h"
#include "helper_library.h"
#include "kOmmxLoweringLibrary.h"
#include "kOmmxLoweringLibraryRegistry.h"
#include "library_linker.h"
#include "module_builder.h"
#include "module_requirements.h"
#include "ommx/constants.h"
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

using InstList = std::list<Instruction>;
using InstIt = InstList::iterator;

// Ray flags the driver must not see (docs/semantics.md 4 and design notes): 0x400
// is not a flag without the extension; OpaqueKHR would commit micro-triangles
// the micromap says to ignore; CullNoOpaqueKHR would cull micromap geometry,
// which the runtime builds non-opaque, before its opaque micro-triangles are
// found. The helpers apply all three from the shadow.
constexpr uint32_t kEmulatedRayFlags = OMMX_RAY_FLAGS_EMULATED;
constexpr uint32_t kVersion1_3 = 0x00010300u;
constexpr uint32_t kVersion1_4 = 0x00010400u;

Status refuse(const Instruction& inst, const std::string& what) {
  return Status::error("error: " + describe(inst) + ": " + what);
}

bool isRayQueryOp(uint32_t op) {
  return (op >= SpvOpRayQueryInitializeKHR && op <= SpvOpRayQueryGetIntersectionTypeKHR) ||
         (op >= SpvOpRayQueryGetRayTMinKHR && op <= SpvOpRayQueryGetIntersectionWorldToObjectKHR);
}

// The ray-query operand of a ray-query instruction.
uint32_t rayQueryOperandIndex(const Instruction& inst) { return inst.resultIndex ? 3 : 1; }

class Pass {
 public:
  Pass(Module& module, const RayQueryLowering::Library& library, const LoweringOptions& options)
      : m_(module),
        builder_(module),
        layerMode_(std::holds_alternative<RegistryBackend>(options.backend)),
        library_(layerMode_ ? library.registry : library.tables),
        options_(options) {
    if (layerMode_) stats_.backend = std::get<RegistryBackend>(options.backend);
  }

  Result<LoweringStats> run() {
    if (Status s = spirv::checkBackend("LoweringOptions", options_.backend); !s) return s;
    if (Status s = checkScope(); !s) return s;
    if (Status s = decideSemantics(); !s) return s;
    removeExtensionDeclarations();
    indexTypes();
    if (!findRayQueryType()) return stats_;  // nothing traces: declarations removed, done
    if (Status s = createShadows(); !s) return s;
    if (sites_.empty()) return stats_;
    if (!layerMode_)
      if (Status s = chooseTableBinding(); !s) return s;
    if (Status s = importHelpers(); !s) return s;
    if (Status s = rewriteSites(); !s) return s;
    listInterfaceVariables();
    return stats_;
  }

 private:
  // ---- 1. Scope --------------------------------------------------------
  Status checkScope() {
    if (options_.rayTracingStage) return {};
    for (const Instruction& ep : m_.entryPoints)
      if (ep.executionModel() == SpvExecutionModelAnyHitKHR)
        return refuse(ep,
                      "an any-hit shader needs the ray-tracing lowering "
                      "(ommx::RayTracingLowering, which ommx-opt uses for ray-tracing stages)");
    for (const Instruction& inst : m_.functions)
      if (inst.opcode() == SpvOpTraceRayKHR) {
        const Instruction* flags = builder_.global(inst.words[2]);
        if (flags && flags->opcode() == SpvOpConstant && (flags->words[3] & OMMX_RAY_FORCE_2_STATE))
          return refuse(inst,
                        "OpTraceRayKHR with ForceOpacityMicromap2State (0x400) needs the "
                        "ray-tracing lowering (ommx::RayTracingLowering, which ommx-opt uses for "
                        "ray-tracing stages)");
      }
    return {};
  }

  // ---- 2. Semantics ----------------------------------------------------
  Status decideSemantics() {
    bool khrDeclared = !m_.opacityMicromapModeInstructions.empty();
    for (const Instruction& e : m_.extensions)
      if (e.literalString(1) == "SPV_KHR_opacity_micromap") khrDeclared = true;
    MicromapSemantics s = options_.semantics;
    if (s == MicromapSemantics::kAuto)
      s = khrDeclared ? MicromapSemantics::kKhr : MicromapSemantics::kExt;
    stats_.semantics = s;

    std::map<uint32_t, uint32_t>
        modeOperand;  // entry point function -> OpacityMicromapIdKHR operand
    for (const Instruction& inst : m_.opacityMicromapModeInstructions) {
      if (inst.opcode() != SpvOpExecutionModeId) continue;
      const Instruction* value = builder_.global(inst.words[3]);
      const uint32_t op = value ? value->opcode() : 0;
      if (op != SpvOpConstantTrue && op != SpvOpConstantFalse && op != SpvOpSpecConstantTrue &&
          op != SpvOpSpecConstantFalse)
        return refuse(inst, "the OpacityMicromapIdKHR operand %" + std::to_string(inst.words[3]) +
                                " is not a boolean constant or specialization constant");
      bool isEntry = false;
      for (const Instruction& ep : m_.entryPoints) isEntry |= ep.entryFunction() == inst.words[1];
      if (!isEntry)
        return refuse(inst, "OpacityMicromapIdKHR names %" + std::to_string(inst.words[1]) +
                                ", which is not an entry point");
      modeOperand[inst.words[1]] = inst.words[3];
    }
    for (const Instruction& ep : m_.entryPoints) {
      const uint32_t fn = ep.entryFunction();
      entryModeOperand_[fn] =
          s == MicromapSemantics::kKhr && modeOperand.count(fn) ? modeOperand[fn] : 0;
    }
    return {};
  }

  // ---- 3. Declarations ---------------------------------------------------
  void removeExtensionDeclarations() {
    const uint32_t removedAside = uint32_t(m_.opacityMicromapModeInstructions.size());
    const size_t before = m_.capabilities.size() + m_.extensions.size() + m_.debug.size();
    // Opaque instructions (ones the grammar does not know) may be short.
    m_.capabilities.remove_if([](const Instruction& i) {
      return i.capability() == spirv::kCapabilityRayTracingOpacityMicromap;
    });
    m_.extensions.remove_if([](const Instruction& i) {
      if (i.words.size() < 2) return false;
      const std::string name = i.literalString(1);
      return name == "SPV_EXT_opacity_micromap" || name == "SPV_KHR_opacity_micromap";
    });
    m_.debug.remove_if([](const Instruction& i) {
      return i.opcode() == SpvOpSourceExtension && i.words.size() >= 2 &&
             i.literalString(1).rfind("GL_EXT_opacity_micromap", 0) == 0;
    });
    const size_t after = m_.capabilities.size() + m_.extensions.size() + m_.debug.size();
    stats_.declarationsRemoved = removedAside + uint32_t(before - after);
    // Set aside by the parse, never serialised: removed from the module now,
    // for a pass that runs after this one on the same module.
    m_.opacityMicromapModeInstructions.clear();
  }

  // ---- 4. Shadows ---------------------------------------------------------
  void indexTypes() {
    for (const Instruction& inst : m_.globals)
      if (inst.typeIndex) typeOf_[inst.resultId()] = inst.typeId();
    for (const Instruction& inst : m_.functions)
      if (inst.typeIndex) typeOf_[inst.resultId()] = inst.typeId();
  }

  bool findRayQueryType() {
    for (const Instruction& inst : m_.globals)
      if (inst.opcode() == SpvOpTypeRayQueryKHR) rayQueryType_ = inst.resultId();
    return rayQueryType_ != 0;
  }

  // A ray query or an array (of arrays) of them.
  bool holdsRayQueries(uint32_t type) const {
    if (type == rayQueryType_) return true;
    const Instruction* t = builder_.global(type);
    if (t && (t->opcode() == SpvOpTypeArray || t->opcode() == SpvOpTypeRuntimeArray))
      return holdsRayQueries(t->words[2]);
    return false;
  }

  // (storage class, pointee) of a pointer type, or nothing.
  std::optional<std::pair<uint32_t, uint32_t>> pointer(uint32_t type) const {
    const Instruction* t = builder_.global(type);
    if (!t || t->opcode() != SpvOpTypePointer) return std::nullopt;
    return std::make_pair(t->words[2], t->words[3]);
  }

  bool isRayQueryPointer(uint32_t type) const {
    auto p = pointer(type);
    return p && holdsRayQueries(p->second);
  }

  // uint for a ray query, the same array shape of uint for arrays.
  uint32_t shadowType(uint32_t type) {
    if (type == rayQueryType_) return builder_.typeUint();
    if (auto it = shadowTypes_.find(type); it != shadowTypes_.end()) return it->second;
    const Instruction* t = builder_.global(type);
    InstructionBuilder b(t->opcode());
    b.result(0).id(shadowType(t->words[2]));
    if (t->opcode() == SpvOpTypeArray) b.id(t->words[3]);
    const uint32_t id = builder_.addUnique(b.build());
    shadowTypes_[type] = id;
    return id;
  }

  uint32_t shadowPointerType(uint32_t rayQueryPointerType) {
    auto p = pointer(rayQueryPointerType);
    return builder_.typePointer(p->first, shadowType(p->second));
  }

  Status createShadows() {
    // Global ray-query variables.
    std::vector<const Instruction*> globalRayQueries;
    for (const Instruction& inst : m_.globals)
      if (inst.opcode() == SpvOpVariable && isRayQueryPointer(inst.typeId()))
        globalRayQueries.push_back(&inst);
    for (const Instruction* var : globalRayQueries) {
      const uint32_t type = shadowPointerType(var->typeId());
      const uint32_t shadow = builder_.addUnique(InstructionBuilder(SpvOpVariable)
                                                     .type(type)
                                                     .result(0)
                                                     .literal(var->storageClass())
                                                     .build());
      shadowOf_[var->resultId()] = shadow;
      pathOf_[var->resultId()] = {var->resultId(), {}};
      newGlobals_.push_back(shadow);
      ++stats_.rayQueryObjects;
    }

    // Function-local definitions, parameters and uses, in order.
    InstIt function = m_.functions.end();
    std::vector<uint32_t> params;  // of the current function, after shadows
    bool signatureChanged = false;
    std::vector<InstIt> calls;
    for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
      Instruction& inst = *it;
      const uint32_t op = inst.opcode();
      if (op == SpvOpFunction) {
        function = it;
        params.clear();
        signatureChanged = false;
        continue;
      }
      if (op == SpvOpFunctionParameter) {
        params.push_back(inst.typeId());
        if (inst.typeId() == rayQueryType_) {
          // A ray query passed by value: its flags come as a uint beside it.
          const uint32_t flags = m_.takeId();
          it = m_.functions.insert(std::next(it), InstructionBuilder(SpvOpFunctionParameter)
                                                      .type(builder_.typeUint())
                                                      .result(flags)
                                                      .build());
          flagsOfValue_[inst.resultId()] = flags;
          params.push_back(builder_.typeUint());
          signatureChanged = true;
        } else if (isRayQueryPointer(inst.typeId())) {
          const uint32_t type = shadowPointerType(inst.typeId());
          const uint32_t shadow = m_.takeId();
          it = m_.functions.insert(
              std::next(it),
              InstructionBuilder(SpvOpFunctionParameter).type(type).result(shadow).build());
          shadowOf_[inst.resultId()] = shadow;
          pathOf_[inst.resultId()] = {inst.resultId(), {}};
          params.push_back(type);
          signatureChanged = true;
          ++stats_.rayQueryObjects;
        }
        continue;
      }
      if (signatureChanged && (op == SpvOpLabel || op == SpvOpFunctionEnd)) {
        // The function now takes the shadows too.
        const Instruction* fnType = builder_.global(function->words[4]);
        if (!fnType || fnType->opcode() != SpvOpTypeFunction)
          return refuse(*function, "its function type %" + std::to_string(function->words[4]) +
                                       " is not an OpTypeFunction");
        function->words[4] = builder_.typeFunction(fnType->words[2], params);
        changedFunctions_.insert(function->resultId());
        signatureChanged = false;
      }
      if (inst.typeIndex && isRayQueryPointer(inst.typeId())) {
        if (Status s = shadowDefinition(it); !s) return s;
        continue;
      }
      if (op == SpvOpFunctionCall) {
        calls.push_back(it);
        continue;
      }
      bool followed = false;
      if (Status s = followRayQueryValue(it, followed); !s) return s;
      if (followed) continue;
      if (isRayQueryOp(op)) {
        if (function == m_.functions.end())
          return refuse(inst, "ray-query instruction outside a function");
        const uint32_t q = rayQueryOf(inst);
        if (!shadowOf_.count(q))
          return refuse(inst, "its ray-query operand %" + std::to_string(q) +
                                  " is not a ray-query variable, array element or parameter");
        sites_.push_back({it, function});
        continue;
      }
      // Reads of the candidate or committed triangle need nothing: the
      // filter keeps both the driver's.
      if (spirv::readsRayQueryOnly(op)) continue;
      for (uint16_t i : inst.idOperands) {
        if (i == inst.typeIndex || i == inst.resultIndex) continue;
        if (shadowOf_.count(inst.words[i]))
          return refuse(inst, "ray query %" + std::to_string(inst.words[i]) +
                                  " is used by an instruction the pass cannot follow");
        if (flagsOfValue_.count(inst.words[i]))
          return refuse(inst, "the ray-query value %" + std::to_string(inst.words[i]) +
                                  " is used by an instruction the pass cannot follow (only "
                                  "OpStore, OpCopyObject and OpFunctionCall can)");
      }
    }

    // Calls pass each ray-query argument's shadow right after it, matching
    // the parameters added above.
    for (InstIt call : calls) {
      if (!changedFunctions_.count(call->words[3])) continue;
      std::vector<uint32_t> words(call->words.begin(), call->words.begin() + 4);
      std::vector<uint16_t> ids = {1, 2, 3};
      for (size_t i = 4; i < call->words.size(); ++i) {
        ids.push_back(uint16_t(words.size()));
        words.push_back(call->words[i]);
        if (auto s = shadowOf_.find(call->words[i]); s != shadowOf_.end()) {
          ids.push_back(uint16_t(words.size()));
          words.push_back(s->second);
        }
        if (auto f = flagsOfValue_.find(call->words[i]); f != flagsOfValue_.end()) {
          ids.push_back(uint16_t(words.size()));
          words.push_back(f->second);
        }
      }
      call->words = std::move(words);
      call->idOperands = std::move(ids);
      call->setWordCount();
    }
    return {};
  }

  // Ray queries as values (OpTypeRayQueryKHR itself, not a pointer): SPIR-V
  // can load a query, pass it by value and store it into another ray-query
  // variable, which then holds a copy of its state. A value's shadow is the
  // flags it was loaded with, a uint:
  //   %v = OpLoad %rayQuery %q      ->  ... %vf = OpLoad %uint %q_shadow
  //   %c = OpCopyObject %rayQuery %v    %c has %vf
  //   OpStore %q2 %v                ->  ... OpStore %q2_shadow %vf
  //   OpFunctionCall ... %v         ->  ... %v %vf (and a uint parameter
  //                                      after each by-value ray-query one)
  // The ray-query instructions themselves take pointers, so a value only
  // reaches them through a variable it was stored into, whose shadow then
  // holds its flags as the variable holds its state. (Were copies aliases of
  // one query instead, a query initialized again through one copy would
  // show the others the flags of its first initialization: no shader of ours
  // or the CTS does that, and SPIR-V does not say copies alias.)
  Status followRayQueryValue(InstIt& it, bool& followed) {
    Instruction& inst = *it;
    const uint32_t op = inst.opcode();
    followed = true;
    if (op == SpvOpLoad && inst.typeId() == rayQueryType_) {
      auto shadow = shadowOf_.find(inst.words[3]);
      if (shadow == shadowOf_.end())
        return refuse(inst, "it loads a ray query from %" + std::to_string(inst.words[3]) +
                                ", which the pass cannot follow");
      const uint32_t flags = m_.takeId();
      flagsOfValue_[inst.resultId()] = flags;
      it = m_.functions.insert(std::next(it), InstructionBuilder(SpvOpLoad)
                                                  .type(builder_.typeUint())
                                                  .result(flags)
                                                  .id(shadow->second)
                                                  .build());
    } else if (op == SpvOpCopyObject && inst.typeId() == rayQueryType_) {
      auto flags = flagsOfValue_.find(inst.words[3]);
      if (flags == flagsOfValue_.end())
        return refuse(inst, "it copies a ray query the pass cannot follow");
      flagsOfValue_[inst.resultId()] = flags->second;
      return {};
    } else if (op == SpvOpStore && flagsOfValue_.count(inst.words[2])) {
      auto shadow = shadowOf_.find(inst.words[1]);
      if (shadow == shadowOf_.end())
        return refuse(inst, "it stores a ray query into %" + std::to_string(inst.words[1]) +
                                ", which the pass cannot follow");
      it = m_.functions.insert(std::next(it), InstructionBuilder(SpvOpStore)
                                                  .id(shadow->second)
                                                  .id(flagsOfValue_.at(inst.words[2]))
                                                  .build());
    } else {
      followed = false;
    }
    return {};
  }

  // A new pointer to ray queries: a Function variable or an element of a
  // ray-query array. Its shadow is made the same way, right after it.
  Status shadowDefinition(InstIt it) {
    const Instruction& inst = *it;
    const uint32_t type = shadowPointerType(inst.typeId());
    const uint32_t shadow = m_.takeId();
    if (inst.opcode() == SpvOpVariable) {
      m_.functions.insert(std::next(it), InstructionBuilder(SpvOpVariable)
                                             .type(type)
                                             .result(shadow)
                                             .literal(SpvStorageClassFunction)
                                             .build());
      pathOf_[inst.resultId()] = {inst.resultId(), {}};
      ++stats_.rayQueryObjects;
    } else if (inst.opcode() == SpvOpAccessChain || inst.opcode() == SpvOpInBoundsAccessChain) {
      auto base = shadowOf_.find(inst.words[3]);
      if (base == shadowOf_.end())
        return refuse(inst, "the ray-query array %" + std::to_string(inst.words[3]) +
                                " comes from an instruction the pass cannot follow");
      InstructionBuilder b(inst.opcode());
      b.type(type).result(shadow).id(base->second);
      for (size_t i = 4; i < inst.words.size(); ++i) b.id(inst.words[i]);
      m_.functions.insert(std::next(it), b.build());
      RayQueryPath path = pathOf_[inst.words[3]];
      path.indices.insert(path.indices.end(), inst.words.begin() + 4, inst.words.end());
      pathOf_[inst.resultId()] = std::move(path);
    } else {
      return refuse(inst, "a ray-query pointer made by " + spirv::opcodeName(inst.opcode()) +
                              " cannot be followed (only variables, access chains and function "
                              "parameters can)");
    }
    shadowOf_[inst.resultId()] = shadow;
    return {};
  }

  // ---- 5. Helpers and table -------------------------------------------
  Status chooseTableBinding() {
    const auto& table = std::get<TableBackend>(options_.backend);
    auto chosen = spirv::chooseTableBinding(m_, builder_, table.set, table.binding);
    if (!chosen) return chosen.status();
    stats_.backend = TableBinding{chosen->first, chosen->second};
    stats_.tableBound = true;
    return {};
  }

  // One copy of the helpers per kind of ray-query operand at the sites: per
  // storage class (glslang uses Private; other compilers Function), and, for
  // elements of ray-query arrays, per array type and index types, since an
  // element can only be passed as its array and indices.
  Status importHelpers() {
    spirv::LibraryLinker linker(builder_, library_.module);
    // Layer mode: the registry's address words replace the library's spec
    // constants, in every function that reads them.
    std::map<uint32_t, uint32_t> baked;
    if (layerMode_) {
      const uint64_t address = std::get<RegistryBackend>(options_.backend).address;
      baked[library_.registryAddress[0]] = builder_.constantUint(uint32_t(address));
      baked[library_.registryAddress[1]] = builder_.constantUint(uint32_t(address >> 32));
    }
    // Only what the sites can call: the partition remaps are table mode's,
    // the custom-index reads layer mode's.
    std::vector<uint32_t Helpers::*> fields = {&Helpers::proceed, &Helpers::aabbOpaque,
                                               &Helpers::filter};
    std::vector<uint32_t> functions = {library_.proceed, library_.aabbOpaque, library_.filter};
    for (int c = 0; c < 2; ++c) {
      if (layerMode_) {
        functions.push_back(library_.customIndex[c]);
      } else {
        functions.push_back(library_.geometryIndex[c]);
        functions.push_back(library_.primitiveIndex[c]);
      }
    }
    for (const Site& site : sites_) {
      const RayQueryPath& path = pathOf_.at(rayQueryOf(*site.inst));
      VariantKey key{typeOf_[path.root], {}};
      for (uint32_t index : path.indices) key.second.push_back(typeOf_[index]);
      if (helpers_.count(key)) continue;
      std::vector<uint32_t> ids;
      if (key.second.empty()) {
        std::map<uint32_t, uint32_t> overrides = baked;
        overrides[library_.rayQueryPointerType] = key.first;
        ids = linker.importFunctions(functions, overrides);
      } else {
        spirv::ParameterExpansion e;
        e.parameterType = library_.rayQueryPointerType;
        e.rootType = key.first;
        e.indexTypes = key.second;
        e.elementType = builder_.typePointer(pointer(key.first)->first, rayQueryType_);
        ids = linker.importFunctions(functions, baked, &e);
      }
      Helpers& h = helpers_[key];
      for (size_t i = 0; i < fields.size(); ++i) h.*fields[i] = ids[i];
      auto id = ids.begin() + fields.size();
      for (int c = 0; c < 2; ++c) {
        if (layerMode_) {
          h.customIndex[c] = *id++;
        } else {
          h.geometryIndex[c] = *id++;
          h.primitiveIndex[c] = *id++;
        }
      }
    }
    if (Status s = spirv::importRequirements(m_, library_.module); !s) return s;
    if (!layerMode_) {
      driverRayFlags_ = linker.importFunction(library_.driverRayFlags, {});
      tableVariable_ = linker.importedVariable(library_.tableVariable);
    }
    // The table buffer and the helpers' per-invocation caches (Private).
    for (uint32_t v : linker.importedVariables()) newGlobals_.push_back(v);
    if (layerMode_) return {};
    for (Instruction& a : m_.annotations)
      if (a.opcode() == SpvOpDecorate && a.decorationTarget() == tableVariable_) {
        const auto& bound = std::get<TableBinding>(stats_.backend);
        if (a.decoration() == SpvDecorationDescriptorSet) a.words[3] = bound.set;
        if (a.decoration() == SpvDecorationBinding) a.words[3] = bound.binding;
      }
    if (m_.version < kVersion1_3) requireExtension("SPV_KHR_storage_buffer_storage_class");
    return {};
  }

  void requireExtension(const std::string& name) {
    for (const Instruction& e : m_.extensions)
      if (e.literalString(1) == name) return;
    m_.extensions.push_back(InstructionBuilder(SpvOpExtension).string(name).build());
  }

  // ---- 6. Sites -------------------------------------------------------------
  struct Site {
    InstIt inst;
    InstIt function;
  };
  struct Helpers {
    uint32_t proceed = 0, aabbOpaque = 0, filter = 0;
    uint32_t geometryIndex[2] = {0, 0}, primitiveIndex[2] = {0, 0};  // table mode
    uint32_t customIndex[2] = {0, 0};                                // layer mode
  };
  // A ray-query pointer as a memory object declaration and the indices into it.
  struct RayQueryPath {
    uint32_t root = 0;
    std::vector<uint32_t> indices;
  };
  using VariantKey = std::pair<uint32_t, std::vector<uint32_t>>;  // root type, index types
  struct FunctionScratch {
    uint32_t flags = 0, enabled = 0;  // Function variables for the helpers' in-parameters
  };

  static uint32_t rayQueryOf(const Instruction& inst) {
    return inst.words[rayQueryOperandIndex(inst)];
  }

  Status rewriteSites() {
    planLoopFusions();
    for (Site& site : sites_) {
      Instruction& inst = *site.inst;
      const uint32_t q = rayQueryOf(inst);
      auto shadow = shadowOf_.find(q);
      if (shadow == shadowOf_.end())
        return refuse(inst, "the ray query %" + std::to_string(q) + " has no known origin");
      switch (inst.opcode()) {
        case SpvOpRayQueryInitializeKHR:
          rewriteInitialize(site, shadow->second);
          break;
        case SpvOpRayQueryProceedKHR:
          if (auto plan = fusions_.find(&inst); plan != fusions_.end())
            fuseWithLoop(site, shadow->second, plan->second);
          else
            rewriteHelperCall(site, shadow->second, true);
          break;
        case SpvOpRayQueryGetIntersectionCandidateAABBOpaqueKHR:
          rewriteHelperCall(site, shadow->second, false);
          break;
        case SpvOpRayQueryGetRayFlagsKHR:
          rewriteGetRayFlags(site, shadow->second);
          break;
        case SpvOpRayQueryGetIntersectionGeometryIndexKHR:
        case SpvOpRayQueryGetIntersectionPrimitiveIndexKHR:
          // The layer gives the driver the application's geometries as they are.
          if (!layerMode_)
            if (Status s = rewriteHitAttribute(site); !s) return s;
          break;
        case SpvOpRayQueryGetIntersectionInstanceCustomIndexKHR:
          // The driver's custom index is the layer's slot.
          if (layerMode_)
            if (Status s = rewriteHitAttribute(site); !s) return s;
          break;
        default:
          break;  // the driver's answer is the native one
      }
    }
    return {};
  }

  void insertBefore(const Site& site, Instruction inst) {
    m_.functions.insert(site.inst, std::move(inst));
  }

  uint32_t asUint(const Site& site, uint32_t value) {
    const uint32_t uintType = builder_.typeUint();
    if (typeOf_[value] == uintType) return value;
    const uint32_t id = m_.takeId();
    insertBefore(site,
                 InstructionBuilder(SpvOpBitcast).type(uintType).result(id).id(value).build());
    return id;
  }

  void rewriteInitialize(Site& site, uint32_t shadow) {
    Instruction& inst = *site.inst;
    const uint32_t flags = inst.words[3];
    insertBefore(site, InstructionBuilder(SpvOpStore).id(shadow).id(asUint(site, flags)).build());
    const Instruction* constant = builder_.global(flags);
    // Layer mode never asks the driver for every candidate
    // (ommxDriverReturnsAll is false there): the flags are only masked.
    const uint32_t enabled = layerMode_ ? builder_.constantBool(true) : enabledValue(site);
    const Instruction* enabledConstant = builder_.global(enabled);
    if (!enabledConstant || enabledConstant->opcode() != SpvOpConstantTrue) {
      // Micromaps may not apply here: the tables decide whether the driver
      // must return every candidate (partitioned geometry).
      const FunctionScratch& scratch = stageHelperArguments(site, shadow, enabled);
      const uint32_t driverFlags = m_.takeId();
      insertBefore(site, InstructionBuilder(SpvOpFunctionCall)
                             .type(builder_.typeUint())
                             .result(driverFlags)
                             .id(driverRayFlags_)
                             .id(scratch.flags)
                             .id(scratch.enabled)
                             .build());
      inst.words[3] = driverFlags;
    } else if (constant && constant->opcode() == SpvOpConstant) {
      inst.words[3] = builder_.constantUint(constant->words[3] & ~kEmulatedRayFlags);
    } else {
      const uint32_t masked = m_.takeId();
      insertBefore(site, InstructionBuilder(SpvOpBitwiseAnd)
                             .type(builder_.typeUint())
                             .result(masked)
                             .id(flags)
                             .id(builder_.constantUint(~kEmulatedRayFlags))
                             .build());
      inst.words[3] = masked;
    }
    ++stats_.initializeSites;
  }

  void rewriteGetRayFlags(Site& site, uint32_t shadow) {
    Instruction& inst = *site.inst;
    const uint32_t resultType = inst.typeId(), result = inst.resultId();
    const uint32_t uintType = builder_.typeUint();
    if (resultType == uintType) {
      *site.inst = InstructionBuilder(SpvOpLoad).type(uintType).result(result).id(shadow).build();
    } else {
      const uint32_t loaded = m_.takeId();
      insertBefore(site,
                   InstructionBuilder(SpvOpLoad).type(uintType).result(loaded).id(shadow).build());
      *site.inst =
          InstructionBuilder(SpvOpBitcast).type(resultType).result(result).id(loaded).build();
    }
    ++stats_.otherSites;
  }

  // Geometry and primitive index of a hit: partitioned geometry reports the
  // application's values through the tables. Custom index of a hit (layer
  // mode): the application's, through the registry.
  Status rewriteHitAttribute(Site& site) {
    Instruction& inst = *site.inst;
    const Instruction* committed = builder_.global(inst.words[4]);
    if (!committed || committed->opcode() != SpvOpConstant || committed->words[3] > 1)
      return refuse(inst, "the Intersection operand must be the constant 0 or 1");
    const uint32_t which = committed->words[3];
    const RayQueryPath& path = pathOf_.at(rayQueryOf(inst));
    VariantKey key{typeOf_[path.root], {}};
    for (uint32_t index : path.indices) key.second.push_back(typeOf_[index]);
    const Helpers& h = helpers_.at(key);
    uint32_t helper, helperType;
    switch (inst.opcode()) {
      case SpvOpRayQueryGetIntersectionGeometryIndexKHR:
        helper = h.geometryIndex[which];
        break;
      case SpvOpRayQueryGetIntersectionPrimitiveIndexKHR:
        helper = h.primitiveIndex[which];
        break;
      default:
        helper = h.customIndex[which];
        break;
    }
    helperType = functionReturnType(helper);
    const uint32_t resultType = inst.typeId(), result = inst.resultId();
    const bool cast = helperType != resultType;  // e.g. a uint result where the helper returns int
    InstructionBuilder call(SpvOpFunctionCall);
    const uint32_t callResult = cast ? m_.takeId() : result;
    call.type(helperType).result(callResult).id(helper).id(path.root);
    for (uint32_t index : path.indices) call.id(index);
    if (cast) {
      insertBefore(site, call.build());
      *site.inst =
          InstructionBuilder(SpvOpBitcast).type(resultType).result(result).id(callResult).build();
    } else {
      *site.inst = call.build();
    }
    ++(helper == h.customIndex[which] ? stats_.customIndexSites : stats_.otherSites);
    return {};
  }

  uint32_t functionReturnType(uint32_t function) {
    if (returnTypes_.empty())
      for (const Instruction& inst : m_.functions)
        if (inst.opcode() == SpvOpFunction) returnTypes_[inst.resultId()] = inst.typeId();
    return returnTypes_[function];
  }

  // Proceed and CandidateAABBOpaque become calls of the linked helpers.
  void rewriteHelperCall(Site& site, uint32_t shadow, bool proceed) {
    Instruction& inst = *site.inst;
    const Helpers& h = helpersFor(inst);
    *site.inst = helperCall(site, shadow, proceed ? h.proceed : h.aabbOpaque, inst.typeId(),
                            inst.resultId(), proceed);
    ++(proceed ? stats_.proceedSites : stats_.otherSites);
  }

  const Helpers& helpersFor(const Instruction& inst) {
    const RayQueryPath& path = pathOf_.at(rayQueryOf(inst));
    VariantKey key{typeOf_[path.root], {}};
    for (uint32_t index : path.indices) key.second.push_back(typeOf_[index]);
    return helpers_.at(key);
  }

  // A call of `helper` for the ray query of the site's instruction, the
  // arguments prepared before the site.
  Instruction helperCall(const Site& site, uint32_t shadow, uint32_t helper, uint32_t resultType,
                         uint32_t result, bool passEnabled) {
    const FunctionScratch& scratch =
        stageHelperArguments(site, shadow, passEnabled ? enabledValue(site) : 0);
    const RayQueryPath& path = pathOf_.at(rayQueryOf(*site.inst));
    InstructionBuilder call(SpvOpFunctionCall);
    call.type(resultType).result(result).id(helper).id(path.root);
    for (uint32_t index : path.indices) call.id(index);
    call.id(scratch.flags);
    if (passEnabled) call.id(scratch.enabled);
    return call.build();
  }

  // glslang passes the helpers' value parameters by pointer to Function
  // variables: before the site, the shadow's flags (and `enabled`, unless
  // 0) go into the function's two.
  const FunctionScratch& stageHelperArguments(const Site& site, uint32_t shadow, uint32_t enabled) {
    const FunctionScratch& scratch = scratchFor(site.function);
    const uint32_t flags = m_.takeId();
    insertBefore(
        site,
        InstructionBuilder(SpvOpLoad).type(builder_.typeUint()).result(flags).id(shadow).build());
    insertBefore(site, InstructionBuilder(SpvOpStore).id(scratch.flags).id(flags).build());
    if (enabled)
      insertBefore(site, InstructionBuilder(SpvOpStore).id(scratch.enabled).id(enabled).build());
    return scratch;
  }

  // ---- 6a. Proceed as the loop condition ----------------------------------
  // The usual shape, `while (rayQueryProceedEXT(q)) body`, in SPIR-V:
  //
  //   H: OpLoopMerge M C            H: OpLoopMerge M C
  //      OpBranch B                    OpBranch B
  //   B: %r = OpRayQueryProceedKHR  B: %r = OpRayQueryProceedKHR    (the driver's)
  //      OpBranchConditional %r T M    OpBranchConditional %r F M
  //                                 F: %d = ommxFilterCandidate(q, flags, on)
  //                                    OpBranchConditional %d T C
  //   C: OpBranch H                 C: OpBranch H
  //
  // (or B is H itself). A candidate the micromap resolves goes round the
  // application's loop instead of a nested one: SIMD lanes stay in step,
  // which on lavapipe is the difference between 0.75x and 0.95x the speed
  // of shader alpha testing (samples/ommx_demo.cpp). C must be just a branch
  // to H, so that skipping a candidate runs none of the application's code;
  // loop-carried values (OpPhi in H) keep their value on that path.
  struct LoopFusion {
    InstIt branch;                // B's OpBranchConditional
    uint32_t block = 0;           // B
    uint32_t body = 0;            // T
    InstIt bodyLabel;             // T's OpLabel, followed by its OpPhis
    uint32_t continueTarget = 0;  // C
    InstIt continueLabel;
    std::vector<uint32_t> continuePredecessors;
    InstIt headerLabel;  // H's OpLabel, followed by its OpPhis
    // T is C itself (optimizers fold a loop's body into its continue block):
    // the fusion first gives the loop a new continue block that only
    // branches back, so skipped candidates bypass the body.
    bool splitContinue = false;
    InstIt loopMerge;   // H's OpLoopMerge
    InstIt bodyBranch;  // T's OpBranch back to H (splitContinue)
  };

  void planLoopFusions() {
    std::map<uint32_t, std::set<uint32_t>> proceedResults;  // per function
    for (const Site& site : sites_)
      if (site.inst->opcode() == SpvOpRayQueryProceedKHR)
        proceedResults[site.function->resultId()].insert(site.inst->resultId());
    std::map<uint32_t, std::unique_ptr<spirv::FunctionBlocks>> blocks;  // per function
    for (const Site& site : sites_) {
      if (site.inst->opcode() != SpvOpRayQueryProceedKHR) continue;
      const uint32_t fn = site.function->resultId();
      auto& fb = blocks[fn];
      if (!fb)
        fb = std::make_unique<spirv::FunctionBlocks>(m_.functions, site.function,
                                                     proceedResults[fn]);
      if (auto plan = planLoopFusion(*fb, site.inst)) fusions_[&*site.inst] = *plan;
    }
  }

  std::optional<LoopFusion> planLoopFusion(const spirv::FunctionBlocks& fb, InstIt proceed) {
    const spirv::Block* b = fb.blockOf(proceed);
    if (!b || !b->complete) return std::nullopt;
    const Instruction& branch = *b->terminator;
    const uint32_t r = proceed->resultId();
    if (branch.opcode() != SpvOpBranchConditional || branch.words[1] != r || fb.useCount(r) != 1)
      return std::nullopt;
    const spirv::Block* header = b;
    if (!b->isLoopHeader()) {
      if (b->merge != b->terminator || b->predecessors.size() != 1) return std::nullopt;
      header = fb.block(b->predecessors[0]);
      if (!header || !header->complete || !header->isLoopHeader() ||
          header->terminator->opcode() != SpvOpBranch)
        return std::nullopt;
    }
    const uint32_t merge = header->merge->words[1], cont = header->merge->words[2];
    const uint32_t body = branch.words[2];
    if (branch.words[3] != merge || body == merge || body == header->label) return std::nullopt;
    const spirv::Block* c = fb.block(cont);
    const spirv::Block* t = fb.block(body);
    if (!c || !t || c == header || !c->complete || c->terminator->opcode() != SpvOpBranch ||
        c->terminator->words[1] != header->label)
      return std::nullopt;
    // C must be a bare branch back (skipped candidates go there), unless it is
    // T itself, a body that ends the iteration (spirv-opt -O folds a loop's
    // body into its continue block): then C is split off T.
    const bool split = body == cont;
    if (!split && c->instructionCount != 2) return std::nullopt;
    if (split && (t->predecessors.size() != 1 || t->merge != t->terminator)) return std::nullopt;
    // H and B run once per candidate the driver finds, not once per
    // candidate the application gets: they may compute, not act.
    if (!onlyComputes(*header, proceed) || !onlyComputes(*b, proceed)) return std::nullopt;
    LoopFusion plan;
    plan.branch = b->terminator;
    plan.block = b->label;
    plan.body = body;
    plan.bodyLabel = t->labelInst;
    plan.continueTarget = cont;
    plan.continueLabel = c->labelInst;
    plan.continuePredecessors = c->predecessors;
    plan.headerLabel = header->labelInst;
    plan.splitContinue = split;
    plan.loopMerge = header->merge;
    plan.bodyBranch = t->terminator;
    return plan;
  }

  // Whether a block holds nothing with an effect besides `proceed`: values,
  // loads, its merge and branch. Anything else (stores, calls, atomics,
  // barriers, other ray-query operations) would repeat for skipped candidates.
  static bool onlyComputes(const spirv::Block& block, InstIt proceed) {
    for (InstIt it = block.labelInst;; ++it) {
      const uint32_t op = it->opcode();
      const bool pure = it == proceed || op == SpvOpLabel || op == SpvOpPhi ||
                        op == SpvOpLoopMerge || op == SpvOpSelectionMerge || op == SpvOpBranch ||
                        op == SpvOpBranchConditional || op == SpvOpLine || op == SpvOpNoLine ||
                        op == SpvOpExtInst || op == SpvOpLoad || op == SpvOpAccessChain ||
                        op == SpvOpInBoundsAccessChain ||
                        (op >= SpvOpVectorExtractDynamic && op <= SpvOpTranspose) ||
                        (op >= SpvOpConvertFToU && op <= SpvOpBitCount);
      if (!pure) return false;
      if (it == block.terminator) return true;
    }
  }

  void fuseWithLoop(Site& site, uint32_t shadow, LoopFusion plan) {
    if (plan.splitContinue) splitContinueBlock(plan);
    const uint32_t filterBlock = m_.takeId(), deliver = m_.takeId();
    const Instruction call =
        helperCall(site, shadow, helpersFor(*site.inst).filter, builder_.typeBool(), deliver, true);
    const InstIt next = std::next(plan.branch);
    m_.functions.insert(next, InstructionBuilder(SpvOpLabel).result(filterBlock).build());
    m_.functions.insert(next, call);
    m_.functions.insert(next, InstructionBuilder(SpvOpBranchConditional)
                                  .id(deliver)
                                  .id(plan.body)
                                  .id(plan.continueTarget)
                                  .build());
    plan.branch->words[2] = filterBlock;
    // T is now entered from F.
    for (InstIt phi = std::next(plan.bodyLabel); phi->opcode() == SpvOpPhi; ++phi)
      for (size_t i = 4; i < phi->words.size(); i += 2)
        if (phi->words[i] == plan.block) phi->words[i] = filterBlock;
    // C is also entered from F, where the loop-carried values are unchanged.
    for (InstIt phi = std::next(plan.headerLabel); phi->opcode() == SpvOpPhi; ++phi)
      for (size_t i = 4; i < phi->words.size(); i += 2) {
        const uint32_t value = phi->words[i - 1];
        if (phi->words[i] != plan.continueTarget || value == phi->resultId()) continue;
        const uint32_t merged = m_.takeId();
        InstructionBuilder b(SpvOpPhi);
        b.type(phi->typeId()).result(merged);
        for (uint32_t pred : plan.continuePredecessors) b.id(value).id(pred);
        b.id(phi->resultId()).id(filterBlock);
        m_.functions.insert(std::next(plan.continueLabel), b.build());
        phi->words[i - 1] = merged;
      }
    ++stats_.proceedSites;
    ++stats_.fusedProceedSites;
  }

  // T was the loop's continue target: give the loop a new one, C', that only
  // branches back to H. T then ends by branching to C', and the header's
  // OpPhis take their back-edge values from C' (which fuseWithLoop merges with
  // the values of a skipped candidate).
  void splitContinueBlock(LoopFusion& plan) {
    const uint32_t body = plan.body, header = plan.headerLabel->resultId();
    const uint32_t cont = m_.takeId();
    const InstIt at = std::next(plan.bodyBranch);
    const InstIt label =
        m_.functions.insert(at, InstructionBuilder(SpvOpLabel).result(cont).build());
    m_.functions.insert(at, InstructionBuilder(SpvOpBranch).id(header).build());
    plan.bodyBranch->words[1] = cont;
    plan.loopMerge->words[2] = cont;
    for (InstIt phi = std::next(plan.headerLabel); phi->opcode() == SpvOpPhi; ++phi)
      for (size_t i = 4; i < phi->words.size(); i += 2)
        if (phi->words[i] == body) phi->words[i] = cont;
    plan.continueTarget = cont;
    plan.continueLabel = label;
    plan.continuePredecessors = {body};
  }

  FunctionScratch& scratchFor(InstIt function) {
    FunctionScratch& s = scratch_[function->resultId()];
    if (s.flags) return s;
    InstIt label = function;
    while (label->opcode() != SpvOpLabel) ++label;
    auto var = [&](uint32_t pointee) {
      const uint32_t id = m_.takeId();
      m_.functions.insert(std::next(label),
                          InstructionBuilder(SpvOpVariable)
                              .type(builder_.typePointer(SpvStorageClassFunction, pointee))
                              .result(id)
                              .literal(SpvStorageClassFunction)
                              .build());
      return id;
    };
    s.flags = var(builder_.typeUint());
    s.enabled = var(builder_.typeBool());
    return s;
  }

  // Whether micromaps apply at a proceed site. When every entry point agrees
  // that is a constant (or the one spec constant); otherwise each entry point
  // stores its value in a Private variable on entry.
  uint32_t enabledFor(uint32_t entryFunction) {
    const uint32_t operand = entryModeOperand_[entryFunction];
    if (operand) return operand;
    return builder_.constantBool(stats_.semantics == MicromapSemantics::kExt);
  }

  uint32_t enabledValue(const Site& site) {
    std::set<uint32_t> values;
    for (const auto& [fn, v] : entryModeOperand_) values.insert(enabledFor(fn));
    if (values.size() == 1) return *values.begin();
    if (!enabledVariable_) {
      const uint32_t ptr = builder_.typePointer(SpvStorageClassPrivate, builder_.typeBool());
      enabledVariable_ = builder_.addUnique(InstructionBuilder(SpvOpVariable)
                                                .type(ptr)
                                                .result(0)
                                                .literal(SpvStorageClassPrivate)
                                                .build());
      newGlobals_.push_back(enabledVariable_);
      for (InstIt it = m_.functions.begin(); it != m_.functions.end(); ++it) {
        if (it->opcode() != SpvOpFunction || !entryModeOperand_.count(it->resultId())) continue;
        const uint32_t value = enabledFor(it->resultId());
        InstIt at = it;
        while (at->opcode() != SpvOpLabel) ++at;
        ++at;
        while (at->opcode() == SpvOpVariable) ++at;
        m_.functions.insert(at,
                            InstructionBuilder(SpvOpStore).id(enabledVariable_).id(value).build());
      }
    }
    const uint32_t loaded = m_.takeId();
    insertBefore(site, InstructionBuilder(SpvOpLoad)
                           .type(builder_.typeBool())
                           .result(loaded)
                           .id(enabledVariable_)
                           .build());
    return loaded;
  }

  // ---- 7. Interfaces ----------------------------------------------------------
  void listInterfaceVariables() {
    // From SPIR-V 1.4 an entry point lists every global it uses.
    if (m_.version < kVersion1_4) return;
    for (Instruction& ep : m_.entryPoints)
      for (uint32_t g : newGlobals_) ep.addInterfaceId(g);
  }

  Module& m_;
  ModuleBuilder builder_;
  const bool layerMode_;
  const spirv::HelperLibrary& library_;  // the backend's
  const LoweringOptions& options_;
  LoweringStats stats_;

  // Entry function -> its OpacityMicromapIdKHR operand (KHR semantics), or 0:
  // true under EXT semantics, false under KHR semantics without the mode.
  std::map<uint32_t, uint32_t> entryModeOperand_;
  std::map<uint32_t, uint32_t> typeOf_;
  uint32_t rayQueryType_ = 0;
  std::map<uint32_t, uint32_t> shadowTypes_;
  std::map<uint32_t, uint32_t> shadowOf_;      // ray-query pointer -> flags pointer
  std::map<uint32_t, uint32_t> flagsOfValue_;  // ray-query value -> its flags (a uint)
  std::set<uint32_t> changedFunctions_;
  std::vector<Site> sites_;
  std::vector<uint32_t> newGlobals_;
  std::map<uint32_t, RayQueryPath> pathOf_;
  std::map<uint32_t, uint32_t> returnTypes_;  // function -> return type, filled after the import
  std::map<VariantKey, Helpers> helpers_;
  std::map<const Instruction*, LoopFusion> fusions_;  // by proceed instruction
  std::map<uint32_t, FunctionScratch> scratch_;
  uint32_t tableVariable_ = 0;
  uint32_t driverRayFlags_ = 0;  // the imported ommxDriverRayFlags
  uint32_t enabledVariable_ = 0;
};

}  // namespace

const char* toString(MicromapSemantics s) {
  switch (s) {
    case MicromapSemantics::kAuto:
      return "auto";
    case MicromapSemantics::kExt:
      return "ext";
    case MicromapSemantics::kKhr:
      return "khr";
  }
  return "?";
}

RayQueryLowering::RayQueryLowering()
    : library_(std::make_unique<Library>(Library{spirv::loadBackendLibraries(
          &spirv::loadHelperLibrary, kOmmxLoweringLibrary,
          "kOmmxLoweringLibrary (ray queries, table mode)", kOmmxLoweringLibraryRegistry,
          "kOmmxLoweringLibraryRegistry (ray queries, layer mode)")})) {}

RayQueryLowering::~RayQueryLowering() = default;

Result<LoweringStats> lowerRayQueriesInPlace(const RayQueryLowering::Library& library,
                                             Module& module, const LoweringOptions& options) {
  if (!library.status) return library.status;
  return Pass(module, library, options).run();
}

Result<LoweringResult> RayQueryLowering::run(std::span<const uint32_t> spirv,
                                             const LoweringOptions& options) const {
  if (!library_->status) return library_->status;
  Result<Module> module = spirv::parseModule(spirv);
  if (!module) return module.status();
  Result<LoweringStats> stats = lowerRayQueriesInPlace(*library_, *module, options);
  if (!stats) return stats.status();
  LoweringResult out;
  out.spirv = module->serialize();
  out.stats = *stats;
  if (Status s =
          validateLowering(spirv, out.spirv, options.validation, "the lowered module", out.notes);
      !s)
    return s;
  return out;
}

Result<LoweringResult> lowerOpacityMicromaps(std::span<const uint32_t> spirv,
                                             const LoweringOptions& options) {
  return RayQueryLowering().run(spirv, options);
}

}  // namespace ommx
