// Where a lowered module's table buffer is bound (docs/table-layout.md,
// "Binding"), shared by the ray-query and ray-tracing passes.
#pragma once

#include <cstdint>
#include <optional>
#include <set>
#include <utility>

#include "module_builder.h"
#include "ommx/core/status.h"
#include "ommx/passes/backend.h"
#include "spirv_module.h"

namespace ommx::spirv {

// The (set, binding) for the table: the ones asked for, else one past the
// highest descriptor set the module uses and OMMX_DEFAULT_BINDING.
// `tableVariables` are copies of the table already in the module (a pass
// that ran before bound them): the same buffer, so never a collision, and
// their set is kept when none is asked for. An error names the variable
// that already holds the binding.
Result<std::pair<uint32_t, uint32_t>> chooseTableBinding(
    const Module& module, const ModuleBuilder& builder, std::optional<uint32_t> set,
    std::optional<uint32_t> binding, const std::set<uint32_t>& tableVariables = {});

// Layer mode's place for the records instead of a binding: a RegistryBackend
// address must be a nonzero 8-byte-aligned device address
// (ommx/registry_layout.h). `options` names the options struct in the error.
Status checkBackend(const char* options, const ommx::Backend& backend);

}  // namespace ommx::spirv
