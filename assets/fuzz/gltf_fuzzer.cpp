// libFuzzer target: any .glb or glTF JSON handed to the loader, the
// micromap reader and the baker (at small levels) must give a result or a
// one-line error, never a crash, a hang, an out-of-memory or undefined
// behaviour. Inputs starting with "glTF" are .glb, all others JSON text.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <span>

#include "ommx/assets/gltf_micromap.h"
#include "tinygltf_includes.h"

namespace {

[[noreturn]] void crash(const char* what, const std::string& message = {}) {
  std::fprintf(stderr, "ommx-fuzz-gltf: %s%s%s\n", what, message.empty() ? "" : ": ",
               message.c_str());
  __builtin_trap();
}

// Errors are one line that says something.
void checkMessage(const std::string& m) {
  if (m.empty() || m.find('\n') != std::string::npos) crash("not a one-line error", m);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> bytes(data, size);
  const bool binary = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  ommx::GltfLoadOptions load;
  load.externalFiles = false;  // the input is all there is; never read the disk
  load.maxImageTexels = 1 << 16;
  auto model = ommx::loadGltfFromMemory(bytes, binary, ".", load);
  if (!model) return checkMessage(model.message()), 0;
  auto existing = ommx::readGltfMicromaps(*model);
  if (!existing) checkMessage(existing.message());

  ommx::BakeOptions options;
  options.threads = 1;
  options.subdivisionLevel = uint32_t(size % 4);  // levels 0..3 keep each run short
  options.automaticLevel = size % 5 == 0;
  options.maxSubdivisionLevel = 3;
  options.format = size % 2 ? ommx::kFormat2State : ommx::kFormat4State;
  options.maxWorkingBytes = 32 << 20;
  int baked = 0;
  for (size_t mi = 0; mi < model->meshes.size(); ++mi)
    for (size_t pi = 0; pi < model->meshes[mi].primitives.size(); ++pi) {
      auto input = ommx::readGltfBakeInput(*model, mi, pi);
      if (!input) {
        checkMessage(input.message());
        continue;
      }
      if (!input->bake) continue;
      auto bake = ommx::bakeOpacityMicromap(input->mesh(), input->test, options);
      if (!bake) {
        checkMessage(bake.message());
        continue;
      }
      if (!existing) continue;  // a broken extension cannot be extended
      if (auto s = ommx::addGltfMicromap(*model, int(mi), int(pi), *bake); !s)
        crash("addGltfMicromap failed", s.message());
      // What was just written must read back.
      if (auto back = ommx::readGltfMicromaps(*model); !back)
        crash("the micromap just added does not read back", back.message());
      ++baked;
    }
  if (!baked) return 0;
  // And the asset as ommx-bake writes it (.glb, buffers embedded) must load
  // again through the same checks.
  auto written = ommx::gltfToGlb(*model);
  if (!written) return checkMessage(written.message()), 0;
  auto again = ommx::loadGltfFromMemory(
      {reinterpret_cast<const uint8_t*>(written->data()), written->size()}, true, ".", load);
  if (!again) crash("the written .glb does not load", again.message());
  if (auto back = ommx::readGltfMicromaps(*again); !back)
    crash("the written .glb's micromaps do not read", back.message());
  return 0;
}
