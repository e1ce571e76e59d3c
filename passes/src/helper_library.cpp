#include "helper_library.h"

#include <spirv/unified1/spirv.h>

#include <map>
#include <string>

namespace ommx::spirv {

Result<HelperLibrary> loadHelperLibrary(std::span<const uint32_t> spirv, Backend backend) {
  Result<Module> parsed = parseModule(spirv);
  if (!parsed) return parsed.status();
  HelperLibrary lib;
  lib.module = std::move(*parsed);
  const Module& m = lib.module;

  std::map<uint32_t, std::string> names;
  for (const Instruction& inst : m.debug)
    if (inst.opcode() == SpvOpName) names[inst.words[1]] = inst.literalString(2);
  std::map<uint32_t, const Instruction*> globals;
  for (const Instruction& inst : m.globals)
    if (inst.resultId()) globals[inst.resultId()] = &inst;

  // glslang names a function "name(" followed by its mangled parameters.
  auto function = [&](const std::string& name) -> uint32_t {
    for (const Instruction& inst : m.functions)
      if (inst.opcode() == SpvOpFunction) {
        auto n = names.find(inst.resultId());
        if (n != names.end() && n->second.rfind(name + "(", 0) == 0) return inst.resultId();
      }
    return 0;
  };
  std::string missing;
  auto need = [&](uint32_t& field, uint32_t id, const std::string& what) {
    field = id;
    if (!id) missing += (missing.empty() ? "" : ", ") + what;
  };
  need(lib.proceed, function("ommxRayQueryProceed"), "ommxRayQueryProceed");
  need(lib.filter, function("ommxFilterCandidate"), "ommxFilterCandidate");
  need(lib.aabbOpaque, function("ommxCandidateAabbOpaque"), "ommxCandidateAabbOpaque");
  need(lib.driverRayFlags, function("ommxDriverRayFlags"), "ommxDriverRayFlags");
  const char* kinds[2] = {"Candidate", "Committed"};
  for (int c = 0; c < 2; ++c) {
    for (auto [field, attribute] : {std::pair{&lib.geometryIndex[c], "GeometryIndex"},
                                    std::pair{&lib.primitiveIndex[c], "PrimitiveIndex"},
                                    std::pair{&lib.customIndex[c], "CustomIndex"}}) {
      const std::string name = std::string("ommx") + kinds[c] + attribute;
      need(*field, function(name), name);
    }
  }

  for (const Instruction& inst : m.functions)
    if (inst.opcode() == SpvOpFunctionParameter) {
      auto t = globals.find(inst.typeId());
      if (t == globals.end() || t->second->opcode() != SpvOpTypePointer) continue;
      auto pointee = globals.find(t->second->words[3]);
      if (pointee != globals.end() && pointee->second->opcode() == SpvOpTypeRayQueryKHR)
        lib.rayQueryPointerType = inst.typeId();
    }
  need(lib.rayQueryPointerType, lib.rayQueryPointerType, "a ray-query parameter");

  if (backend == Backend::kTables) {
    // glslang names an anonymous block's instance ""; find the variable of
    // the OmmxTables block type.
    uint32_t block = 0;
    for (const auto& [id, name] : names)
      if (name == "OmmxTables") block = id;
    uint32_t variable = 0;
    for (const Instruction& inst : m.globals)
      if (inst.opcode() == SpvOpVariable) {
        auto t = globals.find(inst.typeId());
        if (block && t != globals.end() && t->second->words[3] == block) variable = inst.resultId();
      }
    need(lib.tableVariable, variable, "the OmmxTables variable");
  } else {
    const char* words[2] = {"ommxRegistryAddressLo", "ommxRegistryAddressHi"};
    for (int w = 0; w < 2; ++w) {
      uint32_t id = 0;
      for (const auto& [named, name] : names) {
        auto g = globals.find(named);
        if (name == words[w] && g != globals.end() && g->second->opcode() == SpvOpSpecConstant)
          id = named;
      }
      need(lib.registryAddress[w], id, std::string("the spec constant ") + words[w]);
    }
  }
  if (!missing.empty()) return Status::error("error: the helper library lacks " + missing);
  return lib;
}

}  // namespace ommx::spirv
