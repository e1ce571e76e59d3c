// Building real (driver) acceleration structures from host arrays: what the
// emulation hands the driver after it has adjusted geometry and instances.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <span>
#include <vector>

#include "ommx/core/status.h"
#include "ommx/vkutil/context.h"

namespace ommx::vk {

struct TriangleGeometryData {
  std::vector<float> vertices;    // xyz per vertex
  std::vector<uint32_t> indices;  // three per triangle; empty: non-indexed
  VkGeometryFlagsKHR flags = 0;   // VK_GEOMETRY_OPAQUE_BIT_KHR, ...
};

struct AabbGeometryData {
  std::vector<VkAabbPositionsKHR> aabbs;
  VkGeometryFlagsKHR flags = 0;
};

struct GeometryData {
  enum class Type { kTriangles, kAabbs } type = Type::kTriangles;
  TriangleGeometryData triangles;
  AabbGeometryData aabbs;
};

class AccelerationStructure {
 public:
  AccelerationStructure() = default;
  AccelerationStructure(AccelerationStructure&& other) noexcept { *this = std::move(other); }
  AccelerationStructure& operator=(AccelerationStructure&& other) noexcept;
  ~AccelerationStructure() { reset(); }
  void reset();

  VkAccelerationStructureKHR handle() const { return handle_; }
  VkDeviceAddress address() const { return address_; }

 private:
  friend Result<AccelerationStructure> buildAccelerationStructure(
      Context&, VkAccelerationStructureTypeKHR, std::span<const VkAccelerationStructureGeometryKHR>,
      std::span<const uint32_t>, VkBuildAccelerationStructureFlagsKHR);
  Context* context_ = nullptr;
  VkAccelerationStructureKHR handle_ = VK_NULL_HANDLE;
  Buffer storage_;
  VkDeviceAddress address_ = 0;
};

Result<AccelerationStructure> buildBottomLevel(
    Context& context, std::span<const GeometryData> geometries,
    VkBuildAccelerationStructureFlagsKHR flags =
        VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR);

Result<AccelerationStructure> buildTopLevel(
    Context& context, std::span<const VkAccelerationStructureInstanceKHR> instances,
    VkBuildAccelerationStructureFlagsKHR flags =
        VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR);

// A row-major 3x4 identity transform.
VkTransformMatrixKHR identityTransform();

}  // namespace ommx::vk
