// The helpers the pass links into shaders: glsl/ommx/ray_query.glsl compiled
// at build time, once per backend (passes/library/lowering_library.comp),
// parsed once and indexed by the names of the functions and globals the
// pass needs.
#pragma once

#include <span>

#include "ommx/core/status.h"
#include "spirv_module.h"

namespace ommx::spirv {

// Where the helpers read a candidate's records (glsl/ommx/candidate.glsl).
enum class Backend {
  kTables,    // the runtime's table buffer, a descriptor (ommx/tables.glsl)
  kRegistry,  // the layer's registry, through device addresses (ommx/registry.glsl)
};

struct HelperLibrary {
  Module module;
  uint32_t proceed = 0;         // ommxRayQueryProceed(rayQueryEXT, uint, bool)
  uint32_t filter = 0;          // ommxFilterCandidate(rayQueryEXT, uint, bool)
  uint32_t aabbOpaque = 0;      // ommxCandidateAabbOpaque(rayQueryEXT, uint)
  uint32_t driverRayFlags = 0;  // ommxDriverRayFlags(uint, bool)
  // The application's view of a hit, [candidate, committed], (rayQueryEXT):
  uint32_t geometryIndex[2] = {0, 0};   // ommx{Candidate,Committed}GeometryIndex
  uint32_t primitiveIndex[2] = {0, 0};  // ommx{Candidate,Committed}PrimitiveIndex
  uint32_t customIndex[2] = {0, 0};     // ommx{Candidate,Committed}CustomIndex
  uint32_t rayQueryPointerType = 0;     // the helpers' ray-query parameter type (Private)
  // kTables: the OmmxTables block's variable, which the pass binds.
  uint32_t tableVariable = 0;
  // kRegistry: the spec constants ommxRegistryAddressLo/Hi, which the pass
  // replaces by the address's words.
  uint32_t registryAddress[2] = {0, 0};
};

// Parses `spirv` and finds everything the pass uses; an error names what is
// missing (a build defect: the library is compiled with the project).
Result<HelperLibrary> loadHelperLibrary(std::span<const uint32_t> spirv, Backend backend);

}  // namespace ommx::spirv
