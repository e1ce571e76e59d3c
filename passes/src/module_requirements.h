// What a module must declare to hold code linked in from another: the
// capabilities, extensions and addressing model the library's code relies
// on. The linker copies instructions; this makes the target declare what
// they need (e.g. PhysicalStorageBufferAddresses for the registry lookup's
// device-address loads).
#pragma once

#include "ommx/core/status.h"
#include "spirv_module.h"

namespace ommx::spirv {

// Adds to `target` every capability and extension `library` declares that
// `target` lacks, and, when the library addresses PhysicalStorageBuffer64,
// switches the target's addressing model to it (the extension too where the
// target's SPIR-V version predates 1.5, which made it core). Refuses targets
// whose addressing model cannot hold the library's (Physical32/64 are for
// kernels).
Status importRequirements(Module& target, const Module& library);

}  // namespace ommx::spirv
