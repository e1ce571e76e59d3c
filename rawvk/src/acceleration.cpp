#include "rawvk/acceleration.h"

#include <string>

namespace rawvk {
namespace {

// An address inside `buffer` aligned as the driver asks for scratch memory.
VkDeviceAddress aligned(VkDeviceAddress address, VkDeviceSize alignment) {
  if (alignment <= 1) return address;
  return (address + alignment - 1) / alignment * alignment;
}

constexpr VkBufferUsageFlags kBuildInput =
    VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_BIT_KHR;

}  // namespace

void memoryBarrier(VkCommandBuffer cb, VkPipelineStageFlags2 srcStage, VkAccessFlags2 srcAccess,
                   VkPipelineStageFlags2 dstStage, VkAccessFlags2 dstAccess) {
  VkMemoryBarrier2 b{VK_STRUCTURE_TYPE_MEMORY_BARRIER_2};
  b.srcStageMask = srcStage;
  b.srcAccessMask = srcAccess;
  b.dstStageMask = dstStage;
  b.dstAccessMask = dstAccess;
  VkDependencyInfo d{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
  d.memoryBarrierCount = 1;
  d.pMemoryBarriers = &b;
  vkCmdPipelineBarrier2(cb, &d);
}

SceneBuilder::~SceneBuilder() {
  for (auto& b : blases_)
    if (b.as.handle) device_.DestroyAccelerationStructureKHR(device_.device, b.as.handle, nullptr);
  for (auto& m : micromaps_)
    if (m.handle) device_.DestroyMicromapEXT(device_.device, m.handle, nullptr);
}

uint32_t SceneBuilder::addMicromap(const MicromapDesc& desc) {
  const std::string what = "micromap " + std::to_string(micromaps_.size());
  MicromapEntry& m = micromaps_.emplace_back();
  m.desc = desc;
  VkMicromapBuildInfoEXT info{VK_STRUCTURE_TYPE_MICROMAP_BUILD_INFO_EXT};
  info.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
  info.flags = desc.flags;
  info.mode = VK_BUILD_MICROMAP_MODE_BUILD_EXT;
  info.usageCountsCount = uint32_t(m.desc.usage.size());
  info.pUsageCounts = m.desc.usage.data();
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  device_.GetMicromapBuildSizesEXT(device_.device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR,
                                   &info, &sizes);
  m.storage = device_.buffer(sizes.micromapSize, VK_BUFFER_USAGE_MICROMAP_STORAGE_BIT_EXT,
                             what + " storage");
  m.scratch =
      device_.buffer(sizes.buildScratchSize, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, what + " scratch");
  m.triangles = device_.buffer(m.desc.triangles.size() * sizeof(VkMicromapTriangleEXT),
                               VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT,
                               what + " triangle array", m.desc.triangles.data());
  m.data =
      device_.buffer(m.desc.data.size(), VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT,
                     what + " data", m.desc.data.data());
  VkMicromapCreateInfoEXT ci{VK_STRUCTURE_TYPE_MICROMAP_CREATE_INFO_EXT};
  ci.buffer = m.storage->buffer;
  ci.size = sizes.micromapSize;
  ci.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
  check(device_.CreateMicromapEXT(device_.device, &ci, nullptr, &m.handle),
        "vkCreateMicromapEXT (" + what + ")");
  return uint32_t(micromaps_.size() - 1);
}

uint32_t SceneBuilder::addBlas(std::vector<GeometryDesc> geometries,
                               VkBuildAccelerationStructureFlagsKHR flags) {
  const std::string what = "BLAS " + std::to_string(blases_.size());
  BlasEntry& b = blases_.emplace_back();
  b.desc = std::move(geometries);
  b.flags = flags;
  std::vector<uint32_t> counts;
  for (size_t g = 0; g < b.desc.size(); ++g) {
    const GeometryDesc& d = b.desc[g];
    const std::string gw = what + " geometry " + std::to_string(g);
    VkAccelerationStructureGeometryKHR geo{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
    geo.flags = d.flags;
    if (d.aabbs) {
      geo.geometryType = VK_GEOMETRY_TYPE_AABBS_KHR;
      geo.geometry.aabbs = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_AABBS_DATA_KHR};
      geo.geometry.aabbs.stride = sizeof(VkAabbPositionsKHR);
      geo.geometry.aabbs.data.deviceAddress =
          device_
              .buffer(d.boxes.size() * sizeof(VkAabbPositionsKHR), kBuildInput, gw + " boxes",
                      d.boxes.data())
              ->address;
    } else {
      geo.geometryType = VK_GEOMETRY_TYPE_TRIANGLES_KHR;
      auto& t = geo.geometry.triangles;
      t = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_TRIANGLES_DATA_KHR};
      t.vertexFormat = VK_FORMAT_R32G32B32_SFLOAT;
      t.vertexStride = 12;
      t.maxVertex = d.vertices.empty() ? 0 : uint32_t(d.vertices.size() / 3 - 1);
      t.vertexData.deviceAddress =
          device_.buffer(d.vertices.size() * 4, kBuildInput, gw + " vertices", d.vertices.data())
              ->address;
      t.indexType = d.indices.empty() ? VK_INDEX_TYPE_NONE_KHR : VK_INDEX_TYPE_UINT32;
      if (!d.indices.empty())
        t.indexData.deviceAddress =
            device_.buffer(d.indices.size() * 4, kBuildInput, gw + " indices", d.indices.data())
                ->address;
      if (d.micromap) {
        const MicromapBinding& m = *d.micromap;
        VkAccelerationStructureTrianglesOpacityMicromapEXT& omm = b.micromaps.emplace_back();
        omm = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT};
        omm.indexType = m.indexType;
        if (m.indexType != VK_INDEX_TYPE_NONE_KHR)
          omm.indexBuffer.deviceAddress =
              device_
                  .buffer(m.indices.size(), kBuildInput, gw + " micromap indices", m.indices.data())
                  ->address;
        omm.indexStride = m.indexStride;
        omm.baseTriangle = m.baseTriangle;
        omm.usageCountsCount = uint32_t(m.usage.size());
        omm.pUsageCounts = m.usage.empty() ? nullptr : m.usage.data();
        omm.micromap = m.micromap < 0 ? VK_NULL_HANDLE : micromaps_[size_t(m.micromap)].handle;
        t.pNext = &omm;
      }
    }
    b.geometries.push_back(geo);
    counts.push_back(d.primitiveCount());
    b.ranges.push_back({d.primitiveCount(), 0, 0, 0});
  }
  VkAccelerationStructureBuildGeometryInfoKHR info{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
  info.type = VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR;
  info.flags = flags;
  info.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR;
  info.geometryCount = uint32_t(b.geometries.size());
  info.pGeometries = b.geometries.data();
  VkAccelerationStructureBuildSizesInfoKHR sizes{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR};
  device_.GetAccelerationStructureBuildSizesKHR(device_.device,
                                                VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR,
                                                &info, counts.data(), &sizes);
  b.as.storage =
      device_.buffer(sizes.accelerationStructureSize,
                     VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_STORAGE_BIT_KHR, what + " storage");
  const VkDeviceSize align = device_.asProperties.minAccelerationStructureScratchOffsetAlignment;
  b.scratch = device_.buffer(sizes.buildScratchSize + align, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                             what + " scratch");
  b.scratchAddress = aligned(b.scratch->address, align);
  VkAccelerationStructureCreateInfoKHR ci{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_CREATE_INFO_KHR};
  ci.buffer = b.as.storage->buffer;
  ci.size = sizes.accelerationStructureSize;
  ci.type = VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR;
  check(device_.CreateAccelerationStructureKHR(device_.device, &ci, nullptr, &b.as.handle),
        "vkCreateAccelerationStructureKHR (" + what + ")");
  VkAccelerationStructureDeviceAddressInfoKHR ai{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_DEVICE_ADDRESS_INFO_KHR, nullptr, b.as.handle};
  b.as.address = device_.GetAccelerationStructureDeviceAddressKHR(device_.device, &ai);
  return uint32_t(blases_.size() - 1);
}

void SceneBuilder::record(VkCommandBuffer cb) {
  std::vector<VkMicromapBuildInfoEXT> builds;
  for (const MicromapEntry& m : micromaps_) {
    VkMicromapBuildInfoEXT info{VK_STRUCTURE_TYPE_MICROMAP_BUILD_INFO_EXT};
    info.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
    info.flags = m.desc.flags;
    info.mode = VK_BUILD_MICROMAP_MODE_BUILD_EXT;
    info.dstMicromap = m.handle;
    info.usageCountsCount = uint32_t(m.desc.usage.size());
    info.pUsageCounts = m.desc.usage.data();
    info.data.deviceAddress = m.data->address;
    info.scratchData.deviceAddress = m.scratch->address;
    info.triangleArray.deviceAddress = m.triangles->address;
    info.triangleArrayStride = sizeof(VkMicromapTriangleEXT);
    builds.push_back(info);
  }
  if (!builds.empty()) {
    device_.CmdBuildMicromapsEXT(cb, uint32_t(builds.size()), builds.data());
    memoryBarrier(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT,
                  VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
                  VK_PIPELINE_STAGE_2_ACCELERATION_STRUCTURE_BUILD_BIT_KHR,
                  VK_ACCESS_2_MICROMAP_READ_BIT_EXT);
  }
  std::vector<VkAccelerationStructureBuildGeometryInfoKHR> infos;
  std::vector<const VkAccelerationStructureBuildRangeInfoKHR*> ranges;
  for (const BlasEntry& b : blases_) {
    VkAccelerationStructureBuildGeometryInfoKHR info{
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
    info.type = VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR;
    info.flags = b.flags;
    info.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR;
    info.dstAccelerationStructure = b.as.handle;
    info.geometryCount = uint32_t(b.geometries.size());
    info.pGeometries = b.geometries.data();
    info.scratchData.deviceAddress = b.scratchAddress;
    infos.push_back(info);
    ranges.push_back(b.ranges.data());
  }
  if (infos.empty()) return;
  device_.CmdBuildAccelerationStructuresKHR(cb, uint32_t(infos.size()), infos.data(),
                                            ranges.data());
  memoryBarrier(cb, VK_PIPELINE_STAGE_2_ACCELERATION_STRUCTURE_BUILD_BIT_KHR,
                VK_ACCESS_2_ACCELERATION_STRUCTURE_WRITE_BIT_KHR,
                VK_PIPELINE_STAGE_2_ACCELERATION_STRUCTURE_BUILD_BIT_KHR |
                    VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                VK_ACCESS_2_ACCELERATION_STRUCTURE_READ_BIT_KHR);
}

TopLevel::TopLevel(Device& device, const std::vector<VkAccelerationStructureInstanceKHR>& instances,
                   VkBuildAccelerationStructureFlagsKHR flags)
    : device_(device), count_(uint32_t(instances.size())), flags_(flags) {
  instances_ = device_.buffer(instances.size() * sizeof(VkAccelerationStructureInstanceKHR),
                              kBuildInput, "TLAS instances", instances.data());
  VkAccelerationStructureGeometryKHR geo = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
  geo.geometryType = VK_GEOMETRY_TYPE_INSTANCES_KHR;
  geo.geometry.instances = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_INSTANCES_DATA_KHR};
  VkAccelerationStructureBuildGeometryInfoKHR info{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
  info.type = VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR;
  info.flags = flags_;
  info.geometryCount = 1;
  info.pGeometries = &geo;
  VkAccelerationStructureBuildSizesInfoKHR sizes{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR};
  device_.GetAccelerationStructureBuildSizesKHR(
      device_.device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &info, &count_, &sizes);
  as_.storage =
      device_.buffer(sizes.accelerationStructureSize,
                     VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_STORAGE_BIT_KHR, "TLAS storage");
  const VkDeviceSize align = device_.asProperties.minAccelerationStructureScratchOffsetAlignment;
  scratch_ = device_.buffer(sizes.buildScratchSize + align, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                            "TLAS scratch");
  scratchAddress_ = aligned(scratch_->address, align);
  VkAccelerationStructureCreateInfoKHR ci{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_CREATE_INFO_KHR};
  ci.buffer = as_.storage->buffer;
  ci.size = sizes.accelerationStructureSize;
  ci.type = VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR;
  check(device_.CreateAccelerationStructureKHR(device_.device, &ci, nullptr, &as_.handle),
        "vkCreateAccelerationStructureKHR (TLAS of " + std::to_string(count_) + " instances)");
}

TopLevel::~TopLevel() {
  if (as_.handle) device_.DestroyAccelerationStructureKHR(device_.device, as_.handle, nullptr);
  for (Buffer* b : {instances_, scratch_, as_.storage})
    if (b) device_.release(b);
}

void TopLevel::record(VkCommandBuffer cb) {
  VkAccelerationStructureGeometryKHR geo = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
  geo.geometryType = VK_GEOMETRY_TYPE_INSTANCES_KHR;
  geo.geometry.instances = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_INSTANCES_DATA_KHR};
  geo.geometry.instances.data.deviceAddress = instances_->address;
  VkAccelerationStructureBuildGeometryInfoKHR info{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
  info.type = VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR;
  info.flags = flags_;
  info.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR;
  info.dstAccelerationStructure = as_.handle;
  info.geometryCount = 1;
  info.pGeometries = &geo;
  info.scratchData.deviceAddress = scratchAddress_;
  const VkAccelerationStructureBuildRangeInfoKHR range{count_, 0, 0, 0};
  const VkAccelerationStructureBuildRangeInfoKHR* ranges = &range;
  device_.CmdBuildAccelerationStructuresKHR(cb, 1, &info, &ranges);
  memoryBarrier(cb, VK_PIPELINE_STAGE_2_ACCELERATION_STRUCTURE_BUILD_BIT_KHR,
                VK_ACCESS_2_ACCELERATION_STRUCTURE_WRITE_BIT_KHR,
                VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                VK_ACCESS_2_ACCELERATION_STRUCTURE_READ_BIT_KHR);
}

}  // namespace rawvk
