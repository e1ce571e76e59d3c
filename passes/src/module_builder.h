// Find-or-add for the types and constants of a module, so the pass and the
// library linker never create a duplicate of a non-aggregate type (which
// SPIR-V forbids) or of a constant.
#pragma once

#include <map>
#include <vector>

#include "spirv_module.h"

namespace ommx::spirv {

class ModuleBuilder {
 public:
  explicit ModuleBuilder(Module& module);

  Module& module() { return module_; }

  // Returns the id of an equivalent global (type or non-spec constant) if one
  // exists, otherwise appends `inst` with a fresh result id. `inst` carries
  // a placeholder result id of 0.
  uint32_t findOrAdd(Instruction inst);
  // Appends a global that must stay distinct (variables, struct types).
  uint32_t addUnique(Instruction inst);
  // Appends a global whose result id was taken earlier (a pointer type
  // declared ahead by OpTypeForwardPointer), keeping that id.
  void addWithId(Instruction inst);

  uint32_t typeVoid();
  uint32_t typeBool();
  uint32_t typeUint();
  uint32_t typePointer(uint32_t storageClass, uint32_t pointee);
  uint32_t typeFunction(uint32_t returnType, const std::vector<uint32_t>& params);
  uint32_t constantUint(uint32_t value);
  uint32_t constantBool(bool value);

  // The defining global instruction of `id`, or null.
  const Instruction* global(uint32_t id) const;
  void reindex();

  // Whether findOrAdd may merge an instruction with this opcode.
  static bool isDedupable(uint32_t opcode);

 private:
  static std::vector<uint32_t> key(const Instruction& inst);
  Module& module_;
  std::map<std::vector<uint32_t>, uint32_t> byKey_;
  std::map<uint32_t, const Instruction*> byId_;
};

}  // namespace ommx::spirv
