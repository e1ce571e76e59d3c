#include "library_linker.h"

#include <spirv/unified1/spirv.h>

#include <algorithm>

namespace ommx::spirv {

LibraryLinker::LibraryLinker(ModuleBuilder& target, const Module& library)
    : target_(target), library_(library) {
  for (const Instruction& inst : library.globals) {
    if (inst.resultId()) globals_[inst.resultId()] = &inst;
    if (inst.opcode() == SpvOpTypeForwardPointer) forwardPointers_[inst.words[1]] = inst.words[2];
  }
  for (const Instruction& inst : library.extInstImports) globals_[inst.resultId()] = &inst;
  uint32_t current = 0;
  for (const Instruction& inst : library.functions) {
    if (inst.opcode() == SpvOpFunction) current = inst.resultId();
    functionBodies_[current].push_back(&inst);
  }
  for (const Instruction& inst : library.annotations)
    if (inst.opcode() == SpvOpDecorate || inst.opcode() == SpvOpMemberDecorate ||
        inst.opcode() == SpvOpDecorateId)
      decorations_[inst.words[1]].push_back(&inst);
  for (const Instruction& inst : library.debug)
    if (inst.opcode() == SpvOpName) names_[inst.words[1]] = inst.literalString(2);
}

uint32_t LibraryLinker::findFunction(const std::string& name) const {
  for (const auto& [id, n] : names_)
    if (n.rfind(name + "(", 0) == 0 && functionBodies_.count(id)) return id;
  return 0;
}

std::vector<uint32_t> LibraryLinker::importedVariables() const {
  std::vector<uint32_t> ids;
  for (const auto& [libraryId, id] : variables_) ids.push_back(id);
  return ids;
}

uint32_t LibraryLinker::importedVariable(uint32_t libraryId) const {
  auto it = variables_.find(libraryId);
  return it == variables_.end() ? 0 : it->second;
}

Instruction LibraryLinker::remap(const Instruction& inst, IdMap& ids, bool keepResult) {
  Instruction out = inst;
  out.sourceOffset = kNoSourceOffset;
  for (uint16_t i : inst.idOperands) {
    if (i == inst.resultIndex && !keepResult) {
      out.words[i] = 0;
      continue;
    }
    out.words[i] = map(inst.words[i], ids);
  }
  return out;
}

void LibraryLinker::copyDecorations(uint32_t libraryId, uint32_t targetId, IdMap& ids) {
  auto it = decorations_.find(libraryId);
  if (it == decorations_.end()) return;
  for (const Instruction* d : it->second) {
    Instruction copy = *d;
    copy.sourceOffset = kNoSourceOffset;
    copy.words[1] = targetId;
    for (uint16_t i : d->idOperands)
      if (i != 1) copy.words[i] = map(d->words[i], ids);
    target_.module().annotations.push_back(std::move(copy));
  }
}

uint32_t LibraryLinker::importGlobal(const Instruction& inst, IdMap& ids) {
  const uint32_t libId = inst.resultId();
  if (inst.opcode() == SpvOpExtInstImport) {
    const std::string name = inst.literalString(2);
    for (const Instruction& e : target_.module().extInstImports)
      if (e.literalString(2) == name) return e.resultId();
    Instruction copy = inst;
    copy.sourceOffset = kNoSourceOffset;
    copy.words[1] = target_.module().takeId();
    target_.module().extInstImports.push_back(copy);
    return copy.words[1];
  }
  if (inst.opcode() == SpvOpVariable) {
    if (auto it = variables_.find(libId); it != variables_.end()) return it->second;
    Instruction copy = remap(inst, ids, false);
    // The library's Private variables are the helpers' per-invocation
    // caches, written to be empty when zero. glslang initializes globals in
    // main(), which is not imported, and a Private variable without an
    // initializer is undefined: each gets a null initializer instead.
    if (inst.words[3] == SpvStorageClassPrivate && inst.words.size() == 4) {
      const uint32_t pointee = map(globals_.at(inst.words[1])->words[3], ids);
      const uint32_t null =
          target_.findOrAdd(InstructionBuilder(SpvOpConstantNull).type(pointee).result(0).build());
      copy.idOperands.push_back(uint16_t(copy.words.size()));
      copy.words.push_back(null);
      copy.setWordCount();
    }
    const uint32_t id = target_.addUnique(std::move(copy));
    variables_[libId] = id;
    // From SPIR-V 1.4 an entry point lists every global it uses; listing a
    // cache here keeps every pass that imports the helpers (ray queries, ray
    // tracing stages) valid without knowing the library's variables.
    if (inst.words[3] == SpvStorageClassPrivate && target_.module().version >= 0x00010400u)
      for (Instruction& ep : target_.module().entryPoints) ep.addInterfaceId(id);
    copyDecorations(libId, id, ids);
    return id;
  }
  Instruction copy = remap(inst, ids, false);
  // A spec-constant composite of constants an override replaced by plain
  // ones (the registry address words baked in layer mode) is a plain
  // constant: declared so, it gives drivers and tools nothing to specialize
  // (spirv-opt's spec-constant freezing, which the validation layer runs,
  // misplaces debug instructions when it folds one in a module with
  // NonSemantic debug info).
  if (copy.opcode() == SpvOpSpecConstantComposite) {
    bool constant = true;
    for (size_t w = 3; w < copy.words.size(); ++w) {
      const Instruction* c = target_.global(copy.words[w]);
      const uint32_t op = c ? c->opcode() : 0;
      constant &= op == SpvOpConstant || op == SpvOpConstantComposite || op == SpvOpConstantTrue ||
                  op == SpvOpConstantFalse || op == SpvOpConstantNull;
    }
    if (constant) copy.words[0] = (copy.words[0] & 0xFFFF0000u) | SpvOpConstantComposite;
  }
  const bool merge = ModuleBuilder::isDedupable(copy.opcode()) && !decorations_.count(libId);
  const uint32_t id =
      merge ? target_.findOrAdd(std::move(copy)) : target_.addUnique(std::move(copy));
  if (!merge) copyDecorations(libId, id, ids);
  return id;
}

// A pointer type that may be part of a cycle (a block holding a pointer to
// itself): its id is taken and declared ahead in the target first, so that
// importing the pointee can refer to it, then the pointer is added with
// that id. Without a cycle the ahead declaration is redundant but valid, as
// in the library.
uint32_t LibraryLinker::importForwardDeclared(const Instruction& pointer, IdMap& ids) {
  const uint32_t id = target_.module().takeId();
  ids[pointer.resultId()] = id;
  target_.module().globals.push_back(InstructionBuilder(SpvOpTypeForwardPointer)
                                         .id(id)
                                         .literal(forwardPointers_.at(pointer.resultId()))
                                         .build());
  Instruction copy = remap(pointer, ids, true);
  target_.addWithId(std::move(copy));
  copyDecorations(pointer.resultId(), id, ids);
  return id;
}

uint32_t LibraryLinker::map(uint32_t id, IdMap& ids) {
  if (auto it = ids.find(id); it != ids.end()) return it->second;
  if (forwardPointers_.count(id)) return importForwardDeclared(*globals_.at(id), ids);
  if (auto g = globals_.find(id); g != globals_.end()) {
    const uint32_t mapped = importGlobal(*g->second, ids);
    ids[id] = mapped;
    return mapped;
  }
  if (functionBodies_.count(id)) return importFunctionWith(id, ids);
  // A function-local id (result, label or forward reference): a fresh id.
  const uint32_t fresh = target_.module().takeId();
  ids[id] = fresh;
  return fresh;
}

uint32_t LibraryLinker::importFunction(uint32_t function,
                                       const std::map<uint32_t, uint32_t>& overrides) {
  IdMap ids = overrides;
  return importFunctionWith(function, ids);
}

std::vector<uint32_t> LibraryLinker::importFunctions(const std::vector<uint32_t>& functions,
                                                     const std::map<uint32_t, uint32_t>& overrides,
                                                     const ParameterExpansion* expansion) {
  IdMap ids = overrides;
  expansion_ = expansion;
  std::vector<uint32_t> out;
  for (uint32_t f : functions) out.push_back(importFunctionWith(f, ids));
  expansion_ = nullptr;
  return out;
}

// OpFunction with its type rewritten for the expanded parameters.
Instruction LibraryLinker::expandFunctionType(const Instruction& function, IdMap& ids) {
  Instruction copy = remap(function, ids, true);
  const Instruction* type = globals_.at(function.words[4]);
  std::vector<uint32_t> params;
  for (size_t i = 3; i < type->words.size(); ++i) {
    if (type->words[i] == expansion_->parameterType) {
      params.push_back(expansion_->rootType);
      params.insert(params.end(), expansion_->indexTypes.begin(), expansion_->indexTypes.end());
    } else {
      params.push_back(map(type->words[i], ids));
    }
  }
  copy.words[4] = target_.typeFunction(map(type->words[2], ids), params);
  return copy;
}

uint32_t LibraryLinker::importFunctionWith(uint32_t function, IdMap& ids) {
  if (auto it = ids.find(function); it != ids.end()) return it->second;
  const uint32_t newId = target_.module().takeId();
  ids[function] = newId;
  // Copy into a side list first: importing callees appends whole functions
  // to the target, which must not interleave with this one.
  std::list<Instruction> body;
  std::map<uint32_t, std::vector<uint32_t>> expanded;  // library parameter -> root, indices
  std::vector<Instruction> elementChains;              // rebuilt at the top of the first block
  bool inEntryVariables = false;
  for (const Instruction* inst : functionBodies_.at(function)) {
    const uint32_t op = inst->opcode();
    if (inEntryVariables && op != SpvOpVariable) {
      body.insert(body.end(), elementChains.begin(), elementChains.end());
      inEntryVariables = false;
    }
    if (expansion_ && op == SpvOpFunction) {
      body.push_back(expandFunctionType(*inst, ids));
      continue;
    }
    if (expansion_ && op == SpvOpFunctionParameter && inst->typeId() == expansion_->parameterType) {
      std::vector<uint32_t>& parts = expanded[inst->resultId()];
      parts.push_back(target_.module().takeId());
      body.push_back(InstructionBuilder(SpvOpFunctionParameter)
                         .type(expansion_->rootType)
                         .result(parts[0])
                         .build());
      for (uint32_t t : expansion_->indexTypes) {
        parts.push_back(target_.module().takeId());
        body.push_back(
            InstructionBuilder(SpvOpFunctionParameter).type(t).result(parts.back()).build());
      }
      InstructionBuilder chain(SpvOpAccessChain);
      chain.type(expansion_->elementType).result(map(inst->resultId(), ids));
      for (uint32_t part : parts) chain.id(part);
      elementChains.push_back(chain.build());
      continue;
    }
    if (op == SpvOpLabel && !elementChains.empty() &&
        body.back().opcode() == SpvOpFunctionParameter)
      inEntryVariables = true;
    if (op == SpvOpFunctionCall && !expanded.empty()) {
      InstructionBuilder call(SpvOpFunctionCall);
      call.type(map(inst->words[1], ids))
          .result(map(inst->words[2], ids))
          .id(map(inst->words[3], ids));
      for (size_t i = 4; i < inst->words.size(); ++i) {
        auto e = expanded.find(inst->words[i]);
        if (e == expanded.end()) {
          call.id(map(inst->words[i], ids));
        } else {
          for (uint32_t part : e->second) call.id(part);
        }
      }
      body.push_back(call.build());
      continue;
    }
    Instruction copy = remap(*inst, ids, true);
    if (inst->resultId()) copyDecorations(inst->resultId(), copy.resultId(), ids);
    body.push_back(std::move(copy));
  }
  target_.module().functions.splice(target_.module().functions.end(), body);
  if (auto n = names_.find(function); n != names_.end()) {
    // Names precede OpModuleProcessed in the debug section.
    auto& debug = target_.module().debug;
    auto at = std::find_if(debug.begin(), debug.end(),
                           [](const Instruction& i) { return i.opcode() == SpvOpModuleProcessed; });
    debug.insert(at, InstructionBuilder(SpvOpName).id(newId).string(n->second).build());
  }
  return newId;
}

}  // namespace ommx::spirv
