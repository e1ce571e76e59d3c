// libFuzzer target: any text handed to the scene parser must give a scene
// or a one-line error; every scene it accepts must trace through the CPU
// reference and agree with itself under checkRay, without a crash, a hang or
// undefined behaviour.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "ommx/core/reference.h"
#include "ommx/trace/scene_json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  ommx::SceneLimits limits;
  limits.maxRayPrimitiveTests = 1 << 16;  // keeps one input well under the timeout
  auto scene = ommx::parseSceneJson(text, limits);
  if (!scene) {
    const std::string& m = scene.message();
    if (m.empty() || m.find('\n') != std::string::npos) {
      std::fprintf(stderr, "ommx-fuzz-scene: not a one-line error: %s\n", m.c_str());
      __builtin_trap();
    }
    return 0;
  }
  std::vector<ommx::RayTrace> traces;
  for (uint32_t i = 0; i < scene->rays.size(); ++i) {
    traces.push_back(ommx::traceReference(*scene, scene->rays[i]).trace);
    // The reference's own answer conforms to the reference.
    if (const std::string p = ommx::checkRay(*scene, i, traces.back()); !p.empty()) {
      std::fprintf(stderr, "ommx-fuzz-scene: the reference disagrees with itself: %s\n", p.c_str());
      __builtin_trap();
    }
  }
  (void)ommx::traceResultsJson(traces);
  return 0;
}
