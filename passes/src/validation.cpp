// spirv-val with the caller's rules, and the policy for a lowering whose
// output fails them (ommx/passes/validation.h).
#include "ommx/passes/validation.h"

#include <spirv-tools/libspirv.hpp>

#include "spirv_module.h"

namespace ommx {
namespace {

constexpr uint32_t kVersion1_4 = 0x00010400u;
constexpr uint32_t kVersion1_6 = 0x00010600u;

spv_target_env toSpvEnv(TargetEnv env, uint32_t version) {
  switch (env) {
    case TargetEnv::kVulkan1_1:
      return version >= kVersion1_4 ? SPV_ENV_VULKAN_1_1_SPIRV_1_4 : SPV_ENV_VULKAN_1_1;
    case TargetEnv::kVulkan1_3:
      return SPV_ENV_VULKAN_1_3;
    case TargetEnv::kAuto:  // resolved by the caller
    case TargetEnv::kVulkan1_2:
      break;
  }
  return SPV_ENV_VULKAN_1_2;
}

uint32_t versionOf(std::span<const uint32_t> spirv) { return spirv.size() > 1 ? spirv[1] : 0; }

// "word N (OpFoo)" for the validator's position, which counts instructions
// from 1.
std::string where(std::span<const uint32_t> spirv, size_t instruction) {
  size_t at = 5;
  for (size_t n = 1; at < spirv.size() && (spirv[at] >> 16) != 0; ++n) {
    if (n == instruction)
      return "word " + std::to_string(at) + " (" + spirv::opcodeName(spirv[at] & 0xFFFFu) + ")";
    at += spirv[at] >> 16;
  }
  return "module";
}

// spirv-val's messages, "word N (OpFoo): ..." each; empty when it validates.
std::vector<std::string> validatorMessages(std::span<const uint32_t> spirv,
                                           const ValidationOptions& options, TargetEnv env) {
  spvtools::SpirvTools tools(toSpvEnv(env, versionOf(spirv)));
  std::vector<std::string> messages;
  tools.SetMessageConsumer(
      [&](spv_message_level_t, const char*, const spv_position_t& pos, const char* message) {
        messages.push_back(where(spirv, pos.index) + ": " + message);
      });
  spvtools::ValidatorOptions v;
  v.SetRelaxBlockLayout(options.relaxBlockLayout);
  v.SetUniformBufferStandardLayout(options.uniformBufferStandardLayout);
  v.SetScalarBlockLayout(options.scalarBlockLayout);
  v.SetWorkgroupScalarBlockLayout(options.workgroupScalarBlockLayout);
  v.SetSkipBlockLayout(options.skipBlockLayout);
  v.SetAllowLocalSizeId(options.allowLocalSizeId);
  v.SetRelaxLogicalPointer(options.relaxLogicalPointer);
  if (tools.Validate(spirv.data(), spirv.size(), v)) return {};
  if (messages.empty()) messages.push_back("spirv-val rejects the module");
  return messages;
}

std::string firstLine(const std::string& s) { return s.substr(0, s.find('\n')); }

}  // namespace

const char* toString(TargetEnv env) {
  switch (env) {
    case TargetEnv::kAuto:
      return "auto";
    case TargetEnv::kVulkan1_1:
      return "vulkan1.1";
    case TargetEnv::kVulkan1_2:
      return "vulkan1.2";
    case TargetEnv::kVulkan1_3:
      return "vulkan1.3";
  }
  return "?";
}

TargetEnv resolveTargetEnv(TargetEnv env, uint32_t version) {
  if (env != TargetEnv::kAuto) return env;
  return version >= kVersion1_6 ? TargetEnv::kVulkan1_3 : TargetEnv::kVulkan1_2;
}

Status validateSpirv(std::span<const uint32_t> spirv, const ValidationOptions& options) {
  const TargetEnv env = resolveTargetEnv(options.targetEnv, versionOf(spirv));
  const std::vector<std::string> messages = validatorMessages(spirv, options, env);
  if (messages.empty()) return {};
  std::string out = std::string("error: the module does not validate for ") + toString(env) + ":";
  for (const std::string& m : messages) out += "\n  " + m;
  return Status::error(out);
}

Status validateLowering(std::span<const uint32_t> input, std::span<const uint32_t> output,
                        const ValidationOptions& options, const std::string& what,
                        std::vector<std::string>& notes) {
  if (!options.validate) return {};
  // The pass keeps the input's SPIR-V version, so one environment fits both.
  const TargetEnv env = resolveTargetEnv(options.targetEnv, versionOf(input));
  const std::vector<std::string> out = validatorMessages(output, options, env);
  if (out.empty()) return {};
  // Only now is the input validated: it costs as much again.
  const std::vector<std::string> in = validatorMessages(input, options, env);
  if (!in.empty()) {
    notes.push_back(std::string("validation for ") + toString(env) +
                    " skipped: the input does not validate with the same rules either (" +
                    firstLine(in.front()) + ")");
    return {};
  }
  std::string message = "error: ommx defect: " + what + " does not validate for " + toString(env) +
                        " although the input does:";
  for (size_t i = 0; i < out.size(); ++i) message += (i ? "\n  " : " ") + out[i];
  return Status::error(message);
}

}  // namespace ommx
