// Copies functions of a library module (the GLSL lookup compiled at build
// time) into a target module, with everything they reference: types and
// constants are merged with the target's equivalents, global variables and
// decorated aggregates are added once, and ids are renumbered. One function
// may be imported in several variants, each with some library ids replaced
// by target ids first (e.g. the pointer type of a ray-query parameter, for a
// target that keeps ray queries in another storage class, or a library spec
// constant by the target constant it stands for). What the copied code needs
// the module to declare (capabilities, addressing model) is
// module_requirements.h's job.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "module_builder.h"

namespace ommx::spirv {

// A variant in which each parameter of type `parameterType` (a library
// pointer type) is received as an array root plus indices instead: SPIR-V
// without VariablePointers lets a function receive only a whole memory object
// declaration, never an element of an array of them (e.g. of ray queries).
struct ParameterExpansion {
  uint32_t parameterType = 0;        // library id of the parameter's pointer type
  uint32_t rootType = 0;             // target pointer-to-array type
  std::vector<uint32_t> indexTypes;  // target integer types, one per index
  uint32_t elementType = 0;          // target pointer type of the element
};

class LibraryLinker {
 public:
  LibraryLinker(ModuleBuilder& target, const Module& library);

  // The library function whose OpName starts with `name` followed by "(".
  uint32_t findFunction(const std::string& name) const;

  // Imports `function` (and its callees) with `overrides` (library id ->
  // target id) applied; returns the target id of the copy.
  uint32_t importFunction(uint32_t function, const std::map<uint32_t, uint32_t>& overrides);
  // Several functions in one variant: shared callees are copied once.
  std::vector<uint32_t> importFunctions(const std::vector<uint32_t>& functions,
                                        const std::map<uint32_t, uint32_t>& overrides,
                                        const ParameterExpansion* expansion = nullptr);

  // The target id of an imported library global variable (0 if not imported).
  uint32_t importedVariable(uint32_t libraryId) const;

 private:
  using IdMap = std::map<uint32_t, uint32_t>;
  uint32_t map(uint32_t id, IdMap& ids);
  uint32_t importFunctionWith(uint32_t function, IdMap& ids);
  Instruction expandFunctionType(const Instruction& function, IdMap& ids);
  const ParameterExpansion* expansion_ = nullptr;  // of the variant being imported
  uint32_t importGlobal(const Instruction& inst, IdMap& ids);
  uint32_t importForwardDeclared(const Instruction& pointer, IdMap& ids);
  void copyDecorations(uint32_t libraryId, uint32_t targetId, IdMap& ids);
  Instruction remap(const Instruction& inst, IdMap& ids, bool keepResult);

  ModuleBuilder& target_;
  const Module& library_;
  std::map<uint32_t, const Instruction*> globals_;
  // Pointer types the library declares ahead with OpTypeForwardPointer (the
  // buffer_reference blocks glslang emits) -> their storage class.
  std::map<uint32_t, uint32_t> forwardPointers_;
  std::map<uint32_t, std::vector<const Instruction*>> functionBodies_;  // OpFunction..OpFunctionEnd
  std::map<uint32_t, std::vector<const Instruction*>> decorations_;
  std::map<uint32_t, std::string> names_;
  std::map<uint32_t, uint32_t> variables_;  // shared by all variants
};

}  // namespace ommx::spirv
