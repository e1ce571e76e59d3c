// A Scene built on a Vulkan device through the emulation: EmulatedBlas and
// SceneTables decide the driver's geometry and instance flags, the driver
// builds real acceleration structures, and the tables go to a storage
// buffer. Then rays are traced with a lowered compute shader.
#pragma once

#include <span>
#include <vector>

#include "ommx/core/scene.h"
#include "ommx/runtime/scene_tables.h"
#include "ommx/runtime/table_buffer.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/compute.h"
#include "ommx/vkutil/context.h"

namespace ommx::vk {

class DeviceScene {
 public:
  static Result<DeviceScene> build(Context& context, const Scene& scene);

  VkAccelerationStructureKHR tlas() const { return tlas_.handle(); }
  const TableBuffer& tableBuffer() const { return tableBuffer_; }
  const SceneTables& tables() const { return tables_; }
  // For shaders that need the boxes (ommx-trace's AABB policy).
  const Buffer& aabbIndex() const { return aabbIndex_; }
  const Buffer& aabbs() const { return aabbs_; }

 private:
  DeviceScene() = default;
  std::vector<std::vector<uint8_t>> indexStorage_;
  std::vector<EmulatedBlas> emulated_;
  std::vector<AccelerationStructure> blases_;
  AccelerationStructure tlas_;
  SceneTables tables_;
  TableBuffer tableBuffer_;
  Buffer aabbIndex_, aabbs_;
};

// Traces every ray of `scene` with ommx-trace's shader interface (the
// default shader when `shader` is empty, else an already compiled module with
// the same bindings), lowered by the pass at run time.
Result<std::vector<RayTrace>> traceOnDevice(Context& context, const Scene& scene,
                                            std::span<const uint32_t> shader = {},
                                            uint32_t maxCandidates = 64);

}  // namespace ommx::vk
