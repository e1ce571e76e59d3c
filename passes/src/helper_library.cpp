#include "helper_library.h"

#include <spirv/unified1/spirv.h>

#include <map>
#include <string>

namespace ommx::spirv {

Result<LoadedLibrary> loadLibrary(std::span<const uint32_t> spirv, const LibraryRequest& request) {
  const std::string library = std::string("the helper library ") + request.name;
  Result<Module> parsed = parseModule(spirv);
  if (!parsed)
    return Status::error("error: " + library +
                         " does not parse (an ommx build defect): " + parsed.message());
  LoadedLibrary lib;
  lib.module = std::move(*parsed);
  const Module& m = lib.module;

  std::map<uint32_t, std::string> names;
  for (const Instruction& inst : m.debug)
    if (inst.opcode() == SpvOpName) names[inst.words[1]] = inst.literalString(2);
  std::map<uint32_t, const Instruction*> globals;
  for (const Instruction& inst : m.globals)
    if (inst.resultId()) globals[inst.resultId()] = &inst;

  std::string missing;
  auto need = [&](uint32_t id, const std::string& what) {
    if (!id) missing += (missing.empty() ? "" : ", ") + what;
    return id;
  };

  // glslang names a function "name(" followed by its mangled parameters.
  for (const std::string& name : request.functions) {
    uint32_t id = 0;
    for (const Instruction& inst : m.functions)
      if (inst.opcode() == SpvOpFunction) {
        auto n = names.find(inst.resultId());
        if (n != names.end() && n->second.rfind(name + "(", 0) == 0) {
          id = inst.resultId();
          break;
        }
      }
    lib.functions[name] = need(id, name);
  }

  if (request.rayQueryParameter) {
    for (const Instruction& inst : m.functions)
      if (inst.opcode() == SpvOpFunctionParameter) {
        auto t = globals.find(inst.typeId());
        if (t == globals.end() || t->second->opcode() != SpvOpTypePointer) continue;
        auto pointee = globals.find(t->second->words[3]);
        if (pointee != globals.end() && pointee->second->opcode() == SpvOpTypeRayQueryKHR)
          lib.rayQueryPointerType = inst.typeId();
      }
    need(lib.rayQueryPointerType, "a ray-query parameter");
  }

  if (request.backend == Backend::kTables) {
    // glslang names an anonymous block's instance ""; find the variable of
    // the OmmxTables block type.
    uint32_t block = 0;
    for (const auto& [id, name] : names)
      if (name == "OmmxTables") block = id;
    for (const Instruction& inst : m.globals)
      if (inst.opcode() == SpvOpVariable) {
        auto t = globals.find(inst.typeId());
        if (block && t != globals.end() && t->second->words[3] == block)
          lib.tableVariable = inst.resultId();
      }
    need(lib.tableVariable, "the OmmxTables variable");
  } else {
    const char* words[2] = {"ommxRegistryAddressLo", "ommxRegistryAddressHi"};
    for (int w = 0; w < 2; ++w) {
      for (const auto& [named, name] : names) {
        auto g = globals.find(named);
        if (name == words[w] && g != globals.end() && g->second->opcode() == SpvOpSpecConstant)
          lib.registryAddress[w] = named;
      }
      need(lib.registryAddress[w], std::string("the spec constant ") + words[w]);
    }
  }
  if (!missing.empty())
    return Status::error("error: " + library + " lacks " + missing + " (an ommx build defect)");
  return lib;
}

Result<HelperLibrary> loadHelperLibrary(std::span<const uint32_t> spirv, Backend backend,
                                        const char* name) {
  LibraryRequest request;
  request.name = name;
  request.backend = backend;
  request.rayQueryParameter = true;
  request.functions = {"ommxRayQueryProceed", "ommxFilterCandidate", "ommxCandidateAabbOpaque",
                       "ommxDriverRayFlags"};
  const char* kinds[2] = {"Candidate", "Committed"};
  for (const char* kind : kinds)
    for (const char* attribute : {"GeometryIndex", "PrimitiveIndex", "CustomIndex"})
      request.functions.push_back(std::string("ommx") + kind + attribute);
  Result<LoadedLibrary> loaded = loadLibrary(spirv, request);
  if (!loaded) return loaded.status();
  HelperLibrary lib;
  auto& f = loaded->functions;
  lib.proceed = f["ommxRayQueryProceed"];
  lib.filter = f["ommxFilterCandidate"];
  lib.aabbOpaque = f["ommxCandidateAabbOpaque"];
  lib.driverRayFlags = f["ommxDriverRayFlags"];
  for (int c = 0; c < 2; ++c) {
    const std::string prefix = std::string("ommx") + kinds[c];
    lib.geometryIndex[c] = f[prefix + "GeometryIndex"];
    lib.primitiveIndex[c] = f[prefix + "PrimitiveIndex"];
    lib.customIndex[c] = f[prefix + "CustomIndex"];
  }
  lib.rayQueryPointerType = loaded->rayQueryPointerType;
  static_cast<LibraryGlobals&>(lib) = std::move(static_cast<LibraryGlobals&>(*loaded));
  return lib;
}

}  // namespace ommx::spirv
