// The helpers the passes link into shaders: GLSL compiled at build time,
// once per backend (passes/library/*.comp), parsed once and indexed by the
// names of the functions and globals a pass needs. One loader for both
// passes: the ray-query helpers (glsl/ommx/ray_query.glsl) and the
// ray-tracing ones (glsl/ommx/ray_tracing.glsl).
#pragma once

#include <map>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "ommx/core/status.h"
#include "spirv_module.h"

namespace ommx::spirv {

// Where the helpers read a candidate's records (glsl/ommx/candidate.glsl).
enum class Backend {
  kTables,    // the runtime's table buffer, a descriptor (ommx/tables.glsl)
  kRegistry,  // the layer's registry, through device addresses (ommx/registry.glsl)
};

// What loadLibrary finds in a helper library.
struct LibraryRequest {
  const char* name = "";  // for errors: "the helper library <name> lacks ..."
  Backend backend = Backend::kTables;
  // Functions by the name glslang gives them before "(".
  std::vector<std::string> functions;
  bool rayQueryParameter = false;  // find the helpers' ray-query parameter type
};

// What every helper library has, whichever pass links it: the module and
// the globals that tie it to its backend.
struct LibraryGlobals {
  Module module;
  // kTables: the OmmxTables block's variable, which the passes bind.
  uint32_t tableVariable = 0;
  // kRegistry: the spec constants ommxRegistryAddressLo/Hi, which the passes
  // replace by the address's words.
  uint32_t registryAddress[2] = {0, 0};
};

struct LoadedLibrary : LibraryGlobals {
  std::map<std::string, uint32_t> functions;  // each requested name -> its function
  uint32_t rayQueryPointerType = 0;           // the helpers' ray-query parameter type
};

// Parses `spirv` and finds what `request` names. The libraries are compiled
// with the project, so an error is a build defect; it names the library and
// everything missing.
Result<LoadedLibrary> loadLibrary(std::span<const uint32_t> spirv, const LibraryRequest& request);

// The ray-query pass's helpers (glsl/ommx/ray_query.glsl).
struct HelperLibrary : LibraryGlobals {
  uint32_t proceed = 0;         // ommxRayQueryProceed(rayQueryEXT, uint, bool)
  uint32_t filter = 0;          // ommxFilterCandidate(rayQueryEXT, uint, bool)
  uint32_t aabbOpaque = 0;      // ommxCandidateAabbOpaque(rayQueryEXT, uint)
  uint32_t driverRayFlags = 0;  // ommxDriverRayFlags(uint, bool)
  // The application's view of a hit, [candidate, committed], (rayQueryEXT):
  uint32_t geometryIndex[2] = {0, 0};   // ommx{Candidate,Committed}GeometryIndex
  uint32_t primitiveIndex[2] = {0, 0};  // ommx{Candidate,Committed}PrimitiveIndex
  uint32_t customIndex[2] = {0, 0};     // ommx{Candidate,Committed}CustomIndex
  uint32_t rayQueryPointerType = 0;     // the helpers' ray-query parameter type (Private)
};

// loadLibrary for the ray-query helpers; `name` names the library in errors.
Result<HelperLibrary> loadHelperLibrary(std::span<const uint32_t> spirv, Backend backend,
                                        const char* name);

// A pass's helpers compiled over both backends, loaded once per lowering. A
// library that fails to load (a build defect) leaves `status` an error, which
// every run of the pass returns.
template <class Helpers>
struct BackendLibraries {
  Status status;
  Helpers tables;    // table mode
  Helpers registry;  // layer mode
};

// Loads both backends' helpers with `load` (loadHelperLibrary or a pass's
// own); `*Name` names each library in errors.
template <class Helpers>
BackendLibraries<Helpers> loadBackendLibraries(
    Result<Helpers> (*load)(std::span<const uint32_t>, Backend, const char*),
    std::span<const uint32_t> tables, const char* tablesName, std::span<const uint32_t> registry,
    const char* registryName) {
  BackendLibraries<Helpers> out;
  Result<Helpers> t = load(tables, Backend::kTables, tablesName);
  Result<Helpers> r = load(registry, Backend::kRegistry, registryName);
  if (!t)
    out.status = t.status();
  else if (!r)
    out.status = r.status();
  else {
    out.tables = std::move(*t);
    out.registry = std::move(*r);
  }
  return out;
}

}  // namespace ommx::spirv
