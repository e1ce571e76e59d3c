// The ray-query lowering on a module already in memory, for the passes that
// run it before their own on the same module (the ray-tracing stage
// lowering), as RayQueryLowering::run does between its parse and its
// serialisation.
#pragma once

#include "helper_library.h"
#include "ommx/passes/lower_ray_queries.h"
#include "spirv_module.h"

namespace ommx {

// The linked-in helpers of both backends, parsed once per RayQueryLowering.
// A library that fails to load (a build defect) leaves `status` an error,
// which every run() returns.
struct RayQueryLowering::Library : spirv::BackendLibraries<spirv::HelperLibrary> {};

// Lowers the ray queries of `module` in place: no parse, no serialisation,
// no validation (the caller validates what it serialises). On an error
// `module` is left part-way and must be dropped; a library that failed to
// load returns its status.
Result<LoweringStats> lowerRayQueriesInPlace(const RayQueryLowering::Library& library,
                                             spirv::Module& module, const LoweringOptions& options);

}  // namespace ommx
