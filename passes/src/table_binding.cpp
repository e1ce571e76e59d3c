#include "table_binding.h"

#include <spirv/unified1/spirv.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <string>

#include "ommx/table_layout.h"

namespace ommx::spirv {

Result<std::pair<uint32_t, uint32_t>> chooseTableBinding(const Module& m,
                                                         const ModuleBuilder& builder,
                                                         std::optional<uint32_t> set,
                                                         std::optional<uint32_t> binding,
                                                         const std::set<uint32_t>& tables) {
  std::map<uint32_t, std::pair<uint32_t, uint32_t>> setBinding;  // variable -> (set, binding)
  for (const Instruction& a : m.annotations) {
    if (a.opcode() != SpvOpDecorate) continue;
    if (a.words[2] == SpvDecorationDescriptorSet) setBinding[a.words[1]].first = a.words[3];
    if (a.words[2] == SpvDecorationBinding) setBinding[a.words[1]].second = a.words[3];
  }
  uint32_t nextSet = 0;
  for (const auto& [var, sb] : setBinding) nextSet = std::max(nextSet, sb.first + 1);
  if (!set)
    for (uint32_t t : tables)
      if (setBinding.count(t)) nextSet = setBinding[t].first;
  const std::pair<uint32_t, uint32_t> chosen{set.value_or(nextSet),
                                             binding.value_or(OMMX_DEFAULT_BINDING)};
  for (const auto& [var, sb] : setBinding)
    if (!tables.count(var) && sb == chosen) {
      const Instruction* v = builder.global(var);
      return Status::error("error: " + (v ? describe(*v) : "%" + std::to_string(var)) +
                           ": descriptor set " + std::to_string(sb.first) + " binding " +
                           std::to_string(sb.second) +
                           " is already used by the module; choose another with --ommx-set / "
                           "--ommx-binding");
    }
  return chosen;
}

Status checkBackend(const char* options, const ommx::Backend& backend) {
  const auto* registry = std::get_if<RegistryBackend>(&backend);
  if (!registry) return {};
  std::string name = "error: ";
  name.append(options).append("::backend: RegistryBackend::address ");
  if (registry->address == 0) return Status::error(name + "0 is not a device address");
  if (registry->address % 8 != 0) {
    char hex[24];
    std::snprintf(hex, sizeof hex, "0x%llx", static_cast<unsigned long long>(registry->address));
    return Status::error(name + hex + " is not 8-byte aligned (ommx/registry_layout.h)");
  }
  return {};
}

}  // namespace ommx::spirv
