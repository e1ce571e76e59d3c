#include "module_requirements.h"

#include <spirv/unified1/spirv.h>

#include <set>
#include <string>

namespace ommx::spirv {
namespace {

constexpr uint32_t kVersion1_5 = 0x00010500u;

void addExtension(Module& m, const std::string& name) {
  for (const Instruction& e : m.extensions)
    if (e.literalString(1) == name) return;
  m.extensions.push_back(InstructionBuilder(SpvOpExtension).string(name).build());
}

bool hasExtension(const Module& m, const std::string& name) {
  for (const Instruction& e : m.extensions)
    if (e.literalString(1) == name) return true;
  return false;
}

}  // namespace

Status importRequirements(Module& target, const Module& library) {
  std::set<uint32_t> capabilities;
  for (const Instruction& c : target.capabilities) capabilities.insert(c.words[1]);
  for (const Instruction& c : library.capabilities)
    if (capabilities.insert(c.words[1]).second) {
      Instruction copy = c;
      copy.sourceOffset = kNoSourceOffset;
      target.capabilities.push_back(std::move(copy));
    }
  for (const Instruction& e : library.extensions) addExtension(target, e.literalString(1));

  const bool libraryUsesAddresses =
      !library.memoryModel.empty() &&
      library.memoryModel.front().words[1] == SpvAddressingModelPhysicalStorageBuffer64;
  if (!libraryUsesAddresses) return {};
  if (target.memoryModel.empty()) return Status::error("error: the module has no OpMemoryModel");
  Instruction& model = target.memoryModel.front();
  if (model.words[1] != SpvAddressingModelLogical &&
      model.words[1] != SpvAddressingModelPhysicalStorageBuffer64)
    return Status::error("error: " + describe(model) + ": addressing model " +
                         std::to_string(model.words[1]) +
                         " cannot take device-address loads (Logical or "
                         "PhysicalStorageBuffer64 can)");
  model.words[1] = SpvAddressingModelPhysicalStorageBuffer64;
  // A library compiled for SPIR-V 1.5+ needs no extension for it; an older
  // target does (either the KHR or the EXT name will do).
  if (target.version < kVersion1_5 && !hasExtension(target, "SPV_EXT_physical_storage_buffer"))
    addExtension(target, "SPV_KHR_physical_storage_buffer");
  return {};
}

}  // namespace ommx::spirv
