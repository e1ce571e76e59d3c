#include "module_builder.h"

#include <spirv/unified1/spirv.h>

namespace ommx::spirv {

ModuleBuilder::ModuleBuilder(Module& module) : module_(module) { reindex(); }

bool ModuleBuilder::isDedupable(uint32_t opcode) {
  switch (opcode) {
    case SpvOpTypeVoid:
    case SpvOpTypeBool:
    case SpvOpTypeInt:
    case SpvOpTypeFloat:
    case SpvOpTypeVector:
    case SpvOpTypeMatrix:
    case SpvOpTypePointer:
    case SpvOpTypeFunction:
    case SpvOpTypeRayQueryKHR:
    case SpvOpTypeAccelerationStructureKHR:
    case SpvOpConstantTrue:
    case SpvOpConstantFalse:
    case SpvOpConstant:
    case SpvOpConstantComposite:
    case SpvOpConstantNull:
      return true;
    default:
      return false;  // struct/array types may carry decorations; spec constants their SpecId
  }
}

std::vector<uint32_t> ModuleBuilder::key(const Instruction& inst) {
  std::vector<uint32_t> k = inst.words;
  if (inst.resultIndex) k[inst.resultIndex] = 0;
  return k;
}

void ModuleBuilder::reindex() {
  byKey_.clear();
  byId_.clear();
  for (const Instruction& inst : module_.globals) {
    if (inst.resultId()) byId_[inst.resultId()] = &inst;
    if (isDedupable(inst.opcode())) byKey_.emplace(key(inst), inst.resultId());
  }
}

const Instruction* ModuleBuilder::global(uint32_t id) const {
  auto it = byId_.find(id);
  return it == byId_.end() ? nullptr : it->second;
}

uint32_t ModuleBuilder::findOrAdd(Instruction inst) {
  if (isDedupable(inst.opcode())) {
    auto it = byKey_.find(key(inst));
    if (it != byKey_.end()) return it->second;
  }
  return addUnique(std::move(inst));
}

uint32_t ModuleBuilder::addUnique(Instruction inst) {
  inst.words[inst.resultIndex] = module_.takeId();
  const uint32_t id = inst.resultId();
  addWithId(std::move(inst));
  return id;
}

void ModuleBuilder::addWithId(Instruction inst) {
  const uint32_t id = inst.resultId();
  module_.globals.push_back(std::move(inst));
  const Instruction& stored = module_.globals.back();
  byId_[id] = &stored;
  if (isDedupable(stored.opcode())) byKey_.emplace(key(stored), id);
}

uint32_t ModuleBuilder::typeVoid() {
  return findOrAdd(InstructionBuilder(SpvOpTypeVoid).result(0).build());
}
uint32_t ModuleBuilder::typeBool() {
  return findOrAdd(InstructionBuilder(SpvOpTypeBool).result(0).build());
}
uint32_t ModuleBuilder::typeUint() {
  return findOrAdd(InstructionBuilder(SpvOpTypeInt).result(0).literal(32).literal(0).build());
}
uint32_t ModuleBuilder::typePointer(uint32_t storageClass, uint32_t pointee) {
  return findOrAdd(
      InstructionBuilder(SpvOpTypePointer).result(0).literal(storageClass).id(pointee).build());
}
uint32_t ModuleBuilder::typeFunction(uint32_t returnType, const std::vector<uint32_t>& params) {
  InstructionBuilder b(SpvOpTypeFunction);
  b.result(0).id(returnType);
  for (uint32_t p : params) b.id(p);
  return findOrAdd(b.build());
}
uint32_t ModuleBuilder::constantUint(uint32_t value) {
  return findOrAdd(
      InstructionBuilder(SpvOpConstant).type(typeUint()).result(0).literal(value).build());
}
uint32_t ModuleBuilder::constantBool(bool value) {
  return findOrAdd(InstructionBuilder(value ? SpvOpConstantTrue : SpvOpConstantFalse)
                       .type(typeBool())
                       .result(0)
                       .build());
}

}  // namespace ommx::spirv
