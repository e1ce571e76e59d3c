// Where a lowered module reads the micromaps: the ommx table buffer, bound as
// a descriptor (docs/table-layout.md), or, in layer mode, the ommx layer's
// registry at a device address (glsl/ommx/registry_layout.h; docs/lowering.md,
// "Layer mode"). One variant, so a module is lowered for exactly one of them.
#pragma once

#include <cstdint>
#include <optional>
#include <variant>

namespace ommx {

// The ommx table buffer as a storage-buffer descriptor. Defaults: set = one
// past the highest descriptor set the module (or pipeline) uses, binding 0.
struct TableBackend {
  std::optional<uint32_t> set;
  std::optional<uint32_t> binding;
};

// Layer mode: the device address of the layer's registry (8-aligned, not 0),
// baked into the module. No descriptor is added; the module addresses
// PhysicalStorageBuffer64 (the device needs bufferDeviceAddress).
struct RegistryBackend {
  uint64_t address = 0;
};

// What the lowering options and pipeline input take.
using Backend = std::variant<TableBackend, RegistryBackend>;

// Where a lowering placed the table buffer: the set and binding chosen.
struct TableBinding {
  uint32_t set = 0;
  uint32_t binding = 0;
  friend bool operator==(const TableBinding&, const TableBinding&) = default;
};

// What a lowering resolved its Backend to: the table's set and binding, or
// the registry address it baked in.
using ResolvedBackend = std::variant<TableBinding, RegistryBackend>;

inline bool operator==(const RegistryBackend& a, const RegistryBackend& b) {
  return a.address == b.address;
}

// The registry address of a layer-mode backend; nullopt in table mode.
inline std::optional<uint64_t> registryAddressOf(const Backend& b) {
  if (const auto* r = std::get_if<RegistryBackend>(&b)) return r->address;
  return std::nullopt;
}
inline std::optional<uint64_t> registryAddressOf(const ResolvedBackend& b) {
  if (const auto* r = std::get_if<RegistryBackend>(&b)) return r->address;
  return std::nullopt;
}

}  // namespace ommx
