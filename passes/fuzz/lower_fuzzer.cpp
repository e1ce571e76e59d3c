// libFuzzer target: any byte string handed to the lowering must give a
// lowered module or an error, never a crash, a hang or undefined behaviour.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "ommx/passes/lower_ray_queries.h"
#include "ommx/passes/lower_ray_tracing.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const ommx::RayQueryLowering lowering;
  std::vector<uint32_t> words(size / 4);
  if (!words.empty()) std::memcpy(words.data(), data, words.size() * 4);
  // The layer's cheap test runs on every module it sees.
  (void)ommx::mayNeedMicromapLowering(words);
  ommx::LoweringOptions options;
  // Validation would reject most mutants early; the pass itself is the target.
  options.validation.validate = (size % 2) == 0;
  // Layer mode takes another library and another import path.
  if (size % 3 == 0) options.backend = ommx::RegistryBackend{0x10000};
  auto result = lowering.run(words, options);
  if (!result.ok() && result.message().rfind("error: ", 0) != 0) __builtin_trap();
  // The ray-tracing lowering takes the same bytes as one stage.
  static const ommx::RayTracingLowering rayTracing;
  ommx::RayTracingStageOptions rt;
  rt.backend = ommx::TableBackend{.set = 1};
  rt.validation = options.validation;
  auto stage = rayTracing.lowerStage(words, rt);
  if (!stage.ok() && stage.message().rfind("error: ", 0) != 0) __builtin_trap();
  return 0;
}
