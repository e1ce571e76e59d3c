// Micromaps and acceleration structures built the way VK_EXT_opacity_micromap
// describes: micromaps with vkCmdBuildMicromapsEXT from inputs at device
// addresses, triangle geometry carrying
// VkAccelerationStructureTrianglesOpacityMicromapEXT in its pNext (index
// buffer at a device address), instances with the extension's flags. All
// builds of a frame are recorded into one command buffer, ordered by
// synchronization2 barriers with the micromap stage and access bits.
#pragma once

#include <vulkan/vulkan.h>

#include <deque>
#include <optional>
#include <vector>

#include "rawvk/device.h"

namespace rawvk {

struct MicromapDesc {
  std::vector<VkMicromapUsageEXT> usage;
  std::vector<VkMicromapTriangleEXT> triangles;  // dataOffset: bytes into data
  std::vector<uint8_t> data;
  VkBuildMicromapFlagsEXT flags = VK_BUILD_MICROMAP_PREFER_FAST_TRACE_BIT_EXT;
};

// One triangle geometry's VkAccelerationStructureTrianglesOpacityMicromapEXT.
struct MicromapBinding {
  VkIndexType indexType = VK_INDEX_TYPE_NONE_KHR;
  std::vector<uint8_t> indices;  // one per triangle at indexStride, uploaded to a device buffer
  VkDeviceSize indexStride = 0;
  uint32_t baseTriangle = 0;
  int micromap = -1;  // what SceneBuilder::addMicromap returned; -1: VK_NULL_HANDLE
  // The (level, format) histogram of the micromap triangles this geometry
  // references: the build-size input the extension asks for.
  std::vector<VkMicromapUsageEXT> usage;
};

struct GeometryDesc {
  bool aabbs = false;
  VkGeometryFlagsKHR flags = 0;
  std::vector<float> vertices;    // triangles: xyz per vertex
  std::vector<uint32_t> indices;  // triangles: empty for non-indexed
  std::vector<VkAabbPositionsKHR> boxes;
  std::optional<MicromapBinding> micromap;
  uint32_t primitiveCount() const {
    if (aabbs) return uint32_t(boxes.size());
    return uint32_t(indices.empty() ? vertices.size() / 9 : indices.size() / 3);
  }
};

struct AccelerationStructure {
  VkAccelerationStructureKHR handle = VK_NULL_HANDLE;
  VkDeviceAddress address = 0;
  Buffer* storage = nullptr;
};

// Synchronization2 memory barrier.
void memoryBarrier(VkCommandBuffer cb, VkPipelineStageFlags2 srcStage, VkAccessFlags2 srcAccess,
                   VkPipelineStageFlags2 dstStage, VkAccessFlags2 dstAccess);

// Micromaps and bottom-level structures: created (and given addresses) when
// added, built when recorded.
class SceneBuilder {
 public:
  explicit SceneBuilder(Device& device) : device_(device) {}
  ~SceneBuilder();
  SceneBuilder(const SceneBuilder&) = delete;
  SceneBuilder& operator=(const SceneBuilder&) = delete;

  uint32_t addMicromap(const MicromapDesc& desc);
  uint32_t addBlas(std::vector<GeometryDesc> geometries,
                   VkBuildAccelerationStructureFlagsKHR flags);
  VkDeviceAddress blasAddress(uint32_t blas) const { return blases_[blas].as.address; }
  VkMicromapEXT micromap(uint32_t i) const { return micromaps_[i].handle; }

  // Micromap builds, a barrier, the BLAS builds, a barrier making them
  // readable by acceleration-structure builds and ray queries.
  void record(VkCommandBuffer cb);

 private:
  struct MicromapEntry {
    VkMicromapEXT handle = VK_NULL_HANDLE;
    Buffer *storage = nullptr, *triangles = nullptr, *data = nullptr, *scratch = nullptr;
    MicromapDesc desc;
  };
  struct BlasEntry {
    std::vector<GeometryDesc> desc;
    std::vector<VkAccelerationStructureGeometryKHR> geometries;
    std::deque<VkAccelerationStructureTrianglesOpacityMicromapEXT> micromaps;
    std::vector<VkAccelerationStructureBuildRangeInfoKHR> ranges;
    VkBuildAccelerationStructureFlagsKHR flags = 0;
    AccelerationStructure as;
    Buffer* scratch = nullptr;
    VkDeviceAddress scratchAddress = 0;
  };
  Device& device_;
  std::deque<MicromapEntry> micromaps_;
  std::deque<BlasEntry> blases_;
};

// A top-level structure over instances in device memory (an array).
class TopLevel {
 public:
  TopLevel(Device& device, const std::vector<VkAccelerationStructureInstanceKHR>& instances,
           VkBuildAccelerationStructureFlagsKHR flags =
               VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR);
  ~TopLevel();
  TopLevel(const TopLevel&) = delete;
  TopLevel& operator=(const TopLevel&) = delete;

  // The build, then a barrier making it readable by ray queries in any shader.
  void record(VkCommandBuffer cb);
  VkAccelerationStructureKHR handle() const { return as_.handle; }

 private:
  Device& device_;
  uint32_t count_ = 0;
  VkBuildAccelerationStructureFlagsKHR flags_ = 0;
  Buffer *instances_ = nullptr, *scratch_ = nullptr;
  VkDeviceAddress scratchAddress_ = 0;
  AccelerationStructure as_;
};

}  // namespace rawvk
