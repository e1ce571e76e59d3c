#include "ommx/vkutil/acceleration_structure.h"

#include <cstring>

namespace ommx::vk {

// Declared as a friend in the header: the one place that creates and builds.
Result<AccelerationStructure> buildAccelerationStructure(
    Context& ctx, VkAccelerationStructureTypeKHR type,
    std::span<const VkAccelerationStructureGeometryKHR> geometries,
    std::span<const uint32_t> primitiveCounts, VkBuildAccelerationStructureFlagsKHR flags);

namespace {

constexpr VkBufferUsageFlags kInputUsage =
    VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_BIT_KHR |
    VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;

}  // namespace

AccelerationStructure& AccelerationStructure::operator=(AccelerationStructure&& o) noexcept {
  if (this != &o) {
    reset();
    context_ = std::exchange(o.context_, nullptr);
    handle_ = std::exchange(o.handle_, VK_NULL_HANDLE);
    storage_ = std::move(o.storage_);
    address_ = std::exchange(o.address_, 0);
  }
  return *this;
}

void AccelerationStructure::reset() {
  if (context_ && handle_)
    context_->vkDestroyAccelerationStructureKHR(context_->device(), handle_, nullptr);
  handle_ = VK_NULL_HANDLE;
  context_ = nullptr;
  storage_.reset();
  address_ = 0;
}

Result<AccelerationStructure> buildAccelerationStructure(
    Context& ctx, VkAccelerationStructureTypeKHR type,
    std::span<const VkAccelerationStructureGeometryKHR> geometries,
    std::span<const uint32_t> primitiveCounts, VkBuildAccelerationStructureFlagsKHR flags) {
  VkAccelerationStructureBuildGeometryInfoKHR build{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
  build.type = type;
  build.flags = flags;
  build.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR;
  build.geometryCount = uint32_t(geometries.size());
  build.pGeometries = geometries.data();
  VkAccelerationStructureBuildSizesInfoKHR sizes{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR};
  ctx.vkGetAccelerationStructureBuildSizesKHR(ctx.device(),
                                              VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR,
                                              &build, primitiveCounts.data(), &sizes);

  AccelerationStructure as;
  as.context_ = &ctx;
  Result<Buffer> storage = ctx.createBuffer(sizes.accelerationStructureSize,
                                            VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_STORAGE_BIT_KHR);
  if (!storage) return storage.status();
  as.storage_ = std::move(*storage);
  VkAccelerationStructureCreateInfoKHR ci{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_CREATE_INFO_KHR};
  ci.buffer = as.storage_.handle();
  ci.size = sizes.accelerationStructureSize;
  ci.type = type;
  if (VkResult r = ctx.vkCreateAccelerationStructureKHR(ctx.device(), &ci, nullptr, &as.handle_);
      r != VK_SUCCESS)
    return Status::error("vkCreateAccelerationStructureKHR failed: " + resultName(r));

  const uint32_t align = ctx.scratchAlignment();
  Result<Buffer> scratch =
      ctx.createBuffer(sizes.buildScratchSize + align, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!scratch) return scratch.status();
  build.dstAccelerationStructure = as.handle_;
  build.scratchData.deviceAddress = (scratch->address() + align - 1) / align * align;

  std::vector<VkAccelerationStructureBuildRangeInfoKHR> ranges(geometries.size());
  for (size_t i = 0; i < geometries.size(); ++i) ranges[i].primitiveCount = primitiveCounts[i];
  const VkAccelerationStructureBuildRangeInfoKHR* rangePtr = ranges.data();
  Status s = ctx.submitAndWait([&](VkCommandBuffer cmd) {
    ctx.vkCmdBuildAccelerationStructuresKHR(cmd, 1, &build, &rangePtr);
  });
  if (!s) return s;

  VkAccelerationStructureDeviceAddressInfoKHR ai{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_DEVICE_ADDRESS_INFO_KHR};
  ai.accelerationStructure = as.handle_;
  as.address_ = ctx.vkGetAccelerationStructureDeviceAddressKHR(ctx.device(), &ai);
  return as;
}

Result<AccelerationStructure> buildBottomLevel(Context& ctx,
                                               std::span<const GeometryData> geometries,
                                               VkBuildAccelerationStructureFlagsKHR flags) {
  // Every geometry's vertices, indices or boxes go into one buffer (one
  // allocation however many geometries: drivers may allow as few as 4096).
  struct Placed {
    size_t vertices = 0, indices = 0, boxes = 0;  // byte offsets
  };
  std::vector<Placed> placed(geometries.size());
  size_t total = 0;
  auto reserve = [&](size_t bytes) {
    const size_t at = total;
    total += (bytes + 15) / 16 * 16;
    return at;
  };
  for (size_t g = 0; g < geometries.size(); ++g) {
    const GeometryData& geo = geometries[g];
    if (geo.type == GeometryData::Type::kTriangles) {
      const TriangleGeometryData& t = geo.triangles;
      if (t.vertices.size() % 3)
        return Status::error("geometry " + std::to_string(g) + ": vertex array is not xyz triples");
      const size_t vertexCount = t.vertices.size() / 3;
      for (size_t i = 0; i < t.indices.size(); ++i)
        if (t.indices[i] >= vertexCount)
          return Status::error("geometry " + std::to_string(g) + ": index " + std::to_string(i) +
                               " = " + std::to_string(t.indices[i]) + " is past the " +
                               std::to_string(vertexCount) + " vertices");
      placed[g].vertices = reserve(t.vertices.size() * 4);
      placed[g].indices = reserve(t.indices.size() * 4);
    } else {
      placed[g].boxes = reserve(geo.aabbs.aabbs.size() * sizeof(VkAabbPositionsKHR));
    }
  }
  Result<Buffer> input = ctx.createBuffer(total, kInputUsage);
  if (!input) return input.status();
  uint8_t* bytes = input->as<uint8_t>();
  const VkDeviceAddress base = input->address();

  std::vector<VkAccelerationStructureGeometryKHR> vkGeometries;
  std::vector<uint32_t> counts;
  for (size_t g = 0; g < geometries.size(); ++g) {
    const GeometryData& geo = geometries[g];
    VkAccelerationStructureGeometryKHR vg{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
    if (geo.type == GeometryData::Type::kTriangles) {
      const TriangleGeometryData& t = geo.triangles;
      const uint32_t vertexCount = uint32_t(t.vertices.size() / 3);
      std::memcpy(bytes + placed[g].vertices, t.vertices.data(), t.vertices.size() * 4);
      vg.geometryType = VK_GEOMETRY_TYPE_TRIANGLES_KHR;
      auto& tri = vg.geometry.triangles;
      tri.sType = VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_TRIANGLES_DATA_KHR;
      tri.vertexFormat = VK_FORMAT_R32G32B32_SFLOAT;
      tri.vertexData.deviceAddress = base + placed[g].vertices;
      tri.vertexStride = 12;
      tri.maxVertex = vertexCount ? vertexCount - 1 : 0;
      tri.indexType = VK_INDEX_TYPE_NONE_KHR;
      if (!t.indices.empty()) {
        std::memcpy(bytes + placed[g].indices, t.indices.data(), t.indices.size() * 4);
        tri.indexType = VK_INDEX_TYPE_UINT32;
        tri.indexData.deviceAddress = base + placed[g].indices;
      }
      vg.flags = t.flags;
      counts.push_back(t.indices.empty() ? vertexCount / 3 : uint32_t(t.indices.size() / 3));
    } else {
      const AabbGeometryData& a = geo.aabbs;
      std::memcpy(bytes + placed[g].boxes, a.aabbs.data(),
                  a.aabbs.size() * sizeof(VkAabbPositionsKHR));
      vg.geometryType = VK_GEOMETRY_TYPE_AABBS_KHR;
      vg.geometry.aabbs.sType = VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_AABBS_DATA_KHR;
      vg.geometry.aabbs.data.deviceAddress = base + placed[g].boxes;
      vg.geometry.aabbs.stride = sizeof(VkAabbPositionsKHR);
      vg.flags = a.flags;
      counts.push_back(uint32_t(a.aabbs.size()));
    }
    vkGeometries.push_back(vg);
  }
  return buildAccelerationStructure(ctx, VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR,
                                    vkGeometries, counts, flags);
}

Result<AccelerationStructure> buildTopLevel(
    Context& ctx, std::span<const VkAccelerationStructureInstanceKHR> instances,
    VkBuildAccelerationStructureFlagsKHR flags) {
  Result<Buffer> ib = ctx.createBuffer(instances.data(), instances.size_bytes(), kInputUsage);
  if (!ib) return ib.status();
  VkAccelerationStructureGeometryKHR vg{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
  vg.geometryType = VK_GEOMETRY_TYPE_INSTANCES_KHR;
  vg.geometry.instances.sType =
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_INSTANCES_DATA_KHR;
  vg.geometry.instances.data.deviceAddress = ib->address();
  const uint32_t count = uint32_t(instances.size());
  return buildAccelerationStructure(ctx, VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR,
                                    std::span(&vg, 1), std::span(&count, 1), flags);
}

VkTransformMatrixKHR identityTransform() {
  VkTransformMatrixKHR m{};
  m.matrix[0][0] = m.matrix[1][1] = m.matrix[2][2] = 1.0f;
  return m;
}

}  // namespace ommx::vk
