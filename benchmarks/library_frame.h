// The layer benchmark's baseline: the frame through the ommx library API
// directly, as an application rewritten for ommx does it (EmulatedBlas and
// SceneTables decide the driver's geometry and instances, the pass lowers
// the shader, the table buffer is bound as one more descriptor), on a device
// without the layer. The Vulkan plumbing is the same rawvk code the layer
// path uses, so the two differ only in what ommx does.
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "ommx/core/scene.h"
#include "rawvk/device.h"

namespace ommx::bench {

class LibraryFrame {
 public:
  // Throws std::runtime_error (rawvk::Error for Vulkan calls).
  LibraryFrame(rawvk::Device& device, const Scene& scene, std::span<const uint32_t> shader,
               uint32_t maxCandidates = 64);
  ~LibraryFrame();

  // One dispatch over every ray, read back; `seconds`: its submission.
  std::vector<RayTrace> trace(double* seconds = nullptr);

  double loweringSeconds = 0, moduleSeconds = 0, pipelineSeconds = 0;
  std::vector<uint32_t> loweredSpirv;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Where the library-lowered modules find the table buffer: one binding past
// ommx-trace's six, in set 0 (rawvk programs have one set).
inline constexpr uint32_t kTableBinding = 6;

}  // namespace ommx::bench
