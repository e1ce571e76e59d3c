// Traversal of micromap geometry through VK_LAYER_OMMX_opacity_micromap, the
// way the conformance tests shape it: micromaps built on the GPU with
// vkCmdBuildMicromapsEXT, attached to BLAS geometry through
// VkAccelerationStructureTrianglesOpacityMicromapEXT, instances carrying the
// extension's flags, and a compute shader (never lowered by the test: the
// layer lowers it at vkCreateShaderModule) tracing one ray per sampled
// micro-triangle centroid. Every ray is compared with ommx core's rules, the
// oracle; the Vulkan path uses no ommx code.
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <vulkan/vulkan.h>

#include <array>
#include <cstring>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "harness.h"
#include "kLayerTraceRgenSpv.h"
#include "kLayerTraceSpv.h"
#include "kLayerTraceVertSpv.h"
#include "kPipelineAhitSpv.h"
#include "kPipelineChitSpv.h"
#include "kPipelineMissSpv.h"
#include "kPipelineRgenSpv.h"
#include "ommx/core/bird_curve.h"     // oracle only
#include "ommx/core/opacity_rules.h"  // oracle only

namespace {
using namespace ommx_layer_test;

constexpr uint32_t kCustomIndexBase = 0x00ABC0;  // the application's custom indices

// The instance flags of the conformance tests' instances, one instance each.
const uint32_t kInstanceFlags[] = {
    0,
    VK_GEOMETRY_INSTANCE_FORCE_OPAQUE_BIT_KHR,
    VK_GEOMETRY_INSTANCE_FORCE_NO_OPAQUE_BIT_KHR,
    VK_GEOMETRY_INSTANCE_FORCE_OPACITY_MICROMAP_2_STATE_EXT,
    VK_GEOMETRY_INSTANCE_DISABLE_OPACITY_MICROMAPS_EXT,
    VK_GEOMETRY_INSTANCE_FORCE_OPACITY_MICROMAP_2_STATE_EXT |
        VK_GEOMETRY_INSTANCE_FORCE_OPAQUE_BIT_KHR,
    VK_GEOMETRY_INSTANCE_FORCE_OPACITY_MICROMAP_2_STATE_EXT |
        VK_GEOMETRY_INSTANCE_FORCE_NO_OPAQUE_BIT_KHR,
    VK_GEOMETRY_INSTANCE_DISABLE_OPACITY_MICROMAPS_EXT | VK_GEOMETRY_INSTANCE_FORCE_OPAQUE_BIT_KHR,
    VK_GEOMETRY_INSTANCE_DISABLE_OPACITY_MICROMAPS_EXT |
        VK_GEOMETRY_INSTANCE_FORCE_NO_OPAQUE_BIT_KHR,
};
constexpr uint32_t kInstances = std::size(kInstanceFlags);

// Ray flags: each opacity flag alone and with ForceOpacityMicromap2State,
// and TerminateOnFirstHit.
constexpr uint32_t kForce2State = 0x400;
const uint32_t kRayFlags[] = {
    0,
    0x1,   // Opaque
    0x2,   // NoOpaque
    0x40,  // CullOpaque
    0x80,  // CullNoOpaque
    0x4,   // TerminateOnFirstHit
    kForce2State,
    kForce2State | 0x2,
    kForce2State | 0x40,
    kForce2State | 0x80,
};

struct AccelerationStructure {
  VkAccelerationStructureKHR handle = VK_NULL_HANDLE;
  Buffer storage;
  VkDeviceAddress address = 0;
};

// How the one BLAS geometry refers to its micromap.
struct Attachment {
  VkIndexType indexType = VK_INDEX_TYPE_UINT32;
  uint32_t baseTriangle = 0;
  bool nullMicromap = false;
  std::vector<uint32_t> indices;  // per geometry triangle, raw (special or index)
  bool geometryOpaque = false;
  // Indices the index buffer holds (the rest of the triangles lie past its
  // end: undefined by the spec, no micromap through the layer).
  uint32_t indicesInBuffer = UINT32_MAX;
  bool micromapStructure = true;  // false: plain geometry, no micromap structure at all
};

class Scene {
 public:
  Scene(Gpu& gpu) : gpu_(gpu) {}
  ~Scene() {
    for (auto& a : structures_)
      gpu_.DestroyAccelerationStructureKHR(gpu_.device, a.handle, nullptr);
  }

  // Triangle t lies in the plane z = 0 at x in [3t, 3t + 2], y in [0, 2]
  // of each instance (instances 3 apart in y).
  static std::array<float, 9> triangle(uint32_t t) {
    const float x = 3.0f * float(t);
    return {x, 0, 0, x + 2, 0, 0, x, 2, 0};
  }

  // `update`: an UPDATE build of that BLAS (built with ALLOW_UPDATE) instead
  // of a new one.
  AccelerationStructure blas(uint32_t triangles, VkMicromapEXT micromap, const Attachment& a,
                             VkBuildAccelerationStructureFlagsKHR flags,
                             const AccelerationStructure* update = nullptr) {
    std::vector<float> vertices;
    for (uint32_t t = 0; t < triangles; ++t) {
      auto v = triangle(t);
      vertices.insert(vertices.end(), v.begin(), v.end());
    }
    Buffer vb = gpu_.buffer(vertices.size() * 4,
                            VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_BIT_KHR);
    std::memcpy(vb.mapped, vertices.data(), vertices.size() * 4);
    // The micromap indices at the type's width, 8 bytes apart (a stride
    // wider than the index).
    const uint32_t size = a.indexType == VK_INDEX_TYPE_UINT16 ? 2 : 4;
    const uint32_t stride = 8;
    const size_t stored = std::min<size_t>(a.indices.size(), a.indicesInBuffer);
    Buffer ib = gpu_.buffer(std::max<size_t>(stored * stride, 4),
                            VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT);
    for (size_t t = 0; t < stored; ++t) std::memcpy(ib.mapped + t * stride, &a.indices[t], size);

    VkAccelerationStructureTrianglesOpacityMicromapEXT omm{
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT};
    omm.indexType = a.indexType;
    omm.indexBuffer.deviceAddress = a.indexType == VK_INDEX_TYPE_NONE_KHR ? 0 : ib.address;
    omm.indexStride = a.indexType == VK_INDEX_TYPE_NONE_KHR ? 0 : stride;
    omm.baseTriangle = a.baseTriangle;
    omm.micromap = a.nullMicromap ? VK_NULL_HANDLE : micromap;
    VkAccelerationStructureGeometryKHR g{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
    g.geometryType = VK_GEOMETRY_TYPE_TRIANGLES_KHR;
    g.flags = a.geometryOpaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
    auto& tri = g.geometry.triangles;
    tri = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_TRIANGLES_DATA_KHR,
           a.micromapStructure ? &omm : nullptr};
    tri.vertexFormat = VK_FORMAT_R32G32B32_SFLOAT;
    tri.vertexData.deviceAddress = vb.address;
    tri.vertexStride = 12;
    tri.maxVertex = triangles * 3 - 1;
    tri.indexType = VK_INDEX_TYPE_NONE_KHR;
    return build(VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR, g, triangles, flags, update);
  }

  // One instance per entry of kInstanceFlags, all of `blas`.
  AccelerationStructure tlas(const AccelerationStructure& blas, bool arrayOfPointers) {
    return tlas(std::vector<VkDeviceAddress>(kInstances, blas.address), arrayOfPointers);
  }
  // Instance i of `blasOf[i]`, with kInstanceFlags[i].
  AccelerationStructure tlas(const std::vector<VkDeviceAddress>& blasOf, bool arrayOfPointers) {
    std::vector<VkAccelerationStructureInstanceKHR> instances(kInstances);
    for (uint32_t i = 0; i < kInstances; ++i) {
      VkAccelerationStructureInstanceKHR& in = instances[i];
      in = {};
      in.transform.matrix[0][0] = in.transform.matrix[1][1] = in.transform.matrix[2][2] = 1;
      in.transform.matrix[1][3] = 3.0f * float(i);
      in.instanceCustomIndex = kCustomIndexBase + i;
      in.mask = 0xFF;
      in.flags = kInstanceFlags[i] | VK_GEOMETRY_INSTANCE_TRIANGLE_FACING_CULL_DISABLE_BIT_KHR;
      in.accelerationStructureReference = blasOf[i];
    }
    Buffer ib = gpu_.buffer(instances.size() * sizeof(instances[0]) + 8 * kInstances,
                            VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_BIT_KHR);
    std::memcpy(ib.mapped, instances.data(), instances.size() * sizeof(instances[0]));
    VkAccelerationStructureGeometryKHR g{VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
    g.geometryType = VK_GEOMETRY_TYPE_INSTANCES_KHR;
    g.geometry.instances = {VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_INSTANCES_DATA_KHR};
    g.geometry.instances.data.deviceAddress = ib.address;
    if (arrayOfPointers) {
      // Pointers after the instances, in reverse order of the instances'
      // storage: the prep must follow each pointer.
      const VkDeviceSize base = instances.size() * sizeof(instances[0]);
      for (uint32_t i = 0; i < kInstances; ++i) {
        const uint64_t p = ib.address + i * sizeof(instances[0]);
        std::memcpy(ib.mapped + base + 8 * i, &p, 8);
      }
      g.geometry.instances.arrayOfPointers = VK_TRUE;
      g.geometry.instances.data.deviceAddress = ib.address + base;
    }
    return build(VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR, g, kInstances, 0);
  }

  // A CLONE copy of `src` into a new acceleration structure of the same size.
  AccelerationStructure clone(const AccelerationStructure& src,
                              VkAccelerationStructureTypeKHR type) {
    AccelerationStructure dst = create(type, src.storage.size);
    VkCommandBuffer cb = gpu_.begin();
    VkCopyAccelerationStructureInfoKHR ci{VK_STRUCTURE_TYPE_COPY_ACCELERATION_STRUCTURE_INFO_KHR};
    ci.src = src.handle;
    ci.dst = dst.handle;
    ci.mode = VK_COPY_ACCELERATION_STRUCTURE_MODE_CLONE_KHR;
    gpu_.CmdCopyAccelerationStructureKHR(cb, &ci);
    submitBuild(cb);
    return dst;
  }

  void destroy(AccelerationStructure& a) {
    for (auto it = structures_.begin(); it != structures_.end(); ++it)
      if (it->handle == a.handle) {
        structures_.erase(it);
        break;
      }
    gpu_.DestroyAccelerationStructureKHR(gpu_.device, a.handle, nullptr);
    a.handle = VK_NULL_HANDLE;
  }

 private:
  // Ends `cb` with the barrier from the build to the traces and submits it.
  void submitBuild(VkCommandBuffer cb) {
    barrier2(cb, VK_PIPELINE_STAGE_2_ACCELERATION_STRUCTURE_BUILD_BIT_KHR,
             VK_ACCESS_2_ACCELERATION_STRUCTURE_WRITE_BIT_KHR,
             VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT |
                 VK_PIPELINE_STAGE_2_ACCELERATION_STRUCTURE_BUILD_BIT_KHR,
             VK_ACCESS_2_ACCELERATION_STRUCTURE_READ_BIT_KHR);
    gpu_.submit(cb);
  }

  AccelerationStructure create(VkAccelerationStructureTypeKHR type, VkDeviceSize size) {
    AccelerationStructure a;
    a.storage = gpu_.buffer(size, VK_BUFFER_USAGE_ACCELERATION_STRUCTURE_STORAGE_BIT_KHR);
    VkAccelerationStructureCreateInfoKHR ci{
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_CREATE_INFO_KHR};
    ci.buffer = a.storage.buffer;
    ci.size = size;
    ci.type = type;
    EXPECT_EQ(gpu_.CreateAccelerationStructureKHR(gpu_.device, &ci, nullptr, &a.handle),
              VK_SUCCESS);
    VkAccelerationStructureDeviceAddressInfoKHR ai{
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_DEVICE_ADDRESS_INFO_KHR, nullptr, a.handle};
    a.address = gpu_.GetAccelerationStructureDeviceAddressKHR(gpu_.device, &ai);
    structures_.push_back(a);
    return a;
  }

  AccelerationStructure build(VkAccelerationStructureTypeKHR type,
                              const VkAccelerationStructureGeometryKHR& g, uint32_t primitives,
                              VkBuildAccelerationStructureFlagsKHR flags,
                              const AccelerationStructure* update = nullptr) {
    VkAccelerationStructureBuildGeometryInfoKHR bi{
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
    bi.type = type;
    bi.flags = flags | VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR;
    bi.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR;
    bi.geometryCount = 1;
    bi.pGeometries = &g;
    VkAccelerationStructureBuildSizesInfoKHR sizes{
        VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR};
    gpu_.GetAccelerationStructureBuildSizesKHR(
        gpu_.device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi, &primitives, &sizes);
    AccelerationStructure a = update ? *update : create(type, sizes.accelerationStructureSize);
    Buffer scratch = gpu_.buffer(std::max(sizes.buildScratchSize, sizes.updateScratchSize) + 256,
                                 VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    bi.dstAccelerationStructure = a.handle;
    if (update) {
      bi.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_UPDATE_KHR;
      bi.srcAccelerationStructure = a.handle;
    }
    bi.scratchData.deviceAddress = (scratch.address + 255) & ~VkDeviceAddress(255);
    VkAccelerationStructureBuildRangeInfoKHR range{primitives, 0, 0, 0};
    const VkAccelerationStructureBuildRangeInfoKHR* ranges = &range;
    VkCommandBuffer cb = gpu_.begin();
    gpu_.CmdBuildAccelerationStructuresKHR(cb, 1, &bi, &ranges);
    submitBuild(cb);
    return a;
  }

  Gpu& gpu_;
  std::vector<AccelerationStructure> structures_;
};

// A pipeline running tests/layer/shaders/trace.glsl in one stage: a compute
// shader, a vertex shader drawn as points with rasterizer discard, or a
// ray-generation shader with a ray query. One ray straight down per origin,
// every triangle candidate confirmed.
// kPipeline*: traceRayEXT from a ray-generation shader, the closest-hit and
// miss shaders recording what was committed, with or without an
// application any-hit (tests/layer/shaders/pipeline.*).
enum class Stage { kCompute, kVertex, kRaygen, kPipeline, kPipelineWithoutAnyHit };

// The trace shaders' interface: the TLAS, the rays and the results, and
// 8 bytes of push constants, visible to every stage.
void createTraceLayout(VkDevice device, VkDescriptorSetLayout& setLayout,
                       VkPipelineLayout& layout) {
  VkDescriptorSetLayoutBinding b[3] = {
      {0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, 1, VK_SHADER_STAGE_ALL},
      {1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_ALL},
      {2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_ALL}};
  VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  li.bindingCount = 3;
  li.pBindings = b;
  vkCreateDescriptorSetLayout(device, &li, nullptr, &setLayout);
  VkPushConstantRange range{VK_SHADER_STAGE_ALL, 0, 8};
  VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pli.setLayoutCount = 1;
  pli.pSetLayouts = &setLayout;
  pli.pushConstantRangeCount = 1;
  pli.pPushConstantRanges = &range;
  vkCreatePipelineLayout(device, &pli, nullptr, &layout);
}

class Tracer {
 public:
  struct Result {
    uint32_t committed, candidates, customIndex, instancePrimitive;
  };

  // `inlineModule` (compute and vertex): the stage carries its module inline
  // (no vkCreateShaderModule; the create info in the stage's pNext).
  explicit Tracer(Gpu& gpu, Stage stage = Stage::kCompute, bool inlineModule = false)
      : gpu_(gpu), stage_(stage) {
    createTraceLayout(gpu.device, setLayout_, layout_);
    VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    if (stage == Stage::kCompute) {
      mi.codeSize = sizeof(kLayerTraceSpv);
      mi.pCode = kLayerTraceSpv;
    } else if (stage == Stage::kVertex) {
      mi.codeSize = sizeof(kLayerTraceVertSpv);
      mi.pCode = kLayerTraceVertSpv;
    } else {
      mi.codeSize = sizeof(kLayerTraceRgenSpv);
      mi.pCode = kLayerTraceRgenSpv;
    }
    VkShaderModule module = VK_NULL_HANDLE;
    if (inlineModule)
      moduleResult = VK_SUCCESS;  // there is no module
    else if (stage != Stage::kPipeline && stage != Stage::kPipelineWithoutAnyHit)
      moduleResult = vkCreateShaderModule(gpu.device, &mi, nullptr, &module);
    VkPipelineShaderStageCreateInfo si{VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    si.module = module;
    si.pName = "main";
    const void* code = mi.pCode;
    const size_t size = mi.codeSize;
    if (inlineModule) si.pNext = &mi;
    if (stage == Stage::kCompute) {
      si.stage = VK_SHADER_STAGE_COMPUTE_BIT;
      VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
      ci.stage = si;
      ci.layout = layout_;
      pipelineResult =
          vkCreateComputePipelines(gpu.device, VK_NULL_HANDLE, 1, &ci, nullptr, &pipeline_);
    } else if (stage == Stage::kVertex) {
      si.stage = VK_SHADER_STAGE_VERTEX_BIT;
      VkPipelineRenderingCreateInfo rendering{VK_STRUCTURE_TYPE_PIPELINE_RENDERING_CREATE_INFO};
      VkPipelineVertexInputStateCreateInfo vi{
          VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO};
      VkPipelineInputAssemblyStateCreateInfo ia{
          VK_STRUCTURE_TYPE_PIPELINE_INPUT_ASSEMBLY_STATE_CREATE_INFO};
      ia.topology = VK_PRIMITIVE_TOPOLOGY_POINT_LIST;
      VkPipelineRasterizationStateCreateInfo rs{
          VK_STRUCTURE_TYPE_PIPELINE_RASTERIZATION_STATE_CREATE_INFO};
      rs.rasterizerDiscardEnable = VK_TRUE;
      rs.lineWidth = 1.0f;
      VkGraphicsPipelineCreateInfo gi{VK_STRUCTURE_TYPE_GRAPHICS_PIPELINE_CREATE_INFO, &rendering};
      gi.stageCount = 1;
      gi.pStages = &si;
      gi.pVertexInputState = &vi;
      gi.pInputAssemblyState = &ia;
      gi.pRasterizationState = &rs;
      gi.layout = layout_;
      pipelineResult =
          vkCreateGraphicsPipelines(gpu.device, VK_NULL_HANDLE, 1, &gi, nullptr, &pipeline_);
    } else if (stage == Stage::kPipeline || stage == Stage::kPipelineWithoutAnyHit) {
      createTracingPipeline(stage == Stage::kPipeline, inlineModule);
    } else {
      si.stage = VK_SHADER_STAGE_RAYGEN_BIT_KHR;
      VkRayTracingShaderGroupCreateInfoKHR group{
          VK_STRUCTURE_TYPE_RAY_TRACING_SHADER_GROUP_CREATE_INFO_KHR};
      group.type = VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR;
      group.generalShader = 0;
      group.closestHitShader = group.anyHitShader = group.intersectionShader = VK_SHADER_UNUSED_KHR;
      VkRayTracingPipelineCreateInfoKHR ri{VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR};
      ri.stageCount = 1;
      ri.pStages = &si;
      ri.groupCount = 1;
      ri.pGroups = &group;
      ri.maxPipelineRayRecursionDepth = 1;
      ri.layout = layout_;
      pipelineResult = gpu.CreateRayTracingPipelinesKHR(gpu.device, VK_NULL_HANDLE, VK_NULL_HANDLE,
                                                        1, &ri, nullptr, &pipeline_);
      if (pipelineResult == VK_SUCCESS) makeShaderBindingTable();
    }
    // What the application passed is its own again once the call returns.
    createInfoIntact = mi.pCode == code && mi.codeSize == size;
    if (module) vkDestroyShaderModule(gpu.device, module, nullptr);
    VkDescriptorPoolSize sizes[2] = {{VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, 1},
                                     {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 2}};
    VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    pi.flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT;
    pi.maxSets = 1;
    pi.poolSizeCount = 2;
    pi.pPoolSizes = sizes;
    vkCreateDescriptorPool(gpu.device, &pi, nullptr, &pool_);
  }
  ~Tracer() {
    vkDestroyDescriptorPool(gpu_.device, pool_, nullptr);
    if (pipeline_) vkDestroyPipeline(gpu_.device, pipeline_, nullptr);
    vkDestroyPipelineLayout(gpu_.device, layout_, nullptr);
    vkDestroyDescriptorSetLayout(gpu_.device, setLayout_, nullptr);
  }

  // One result per origin and ray flag value, flags outermost.
  std::vector<Result> trace(VkAccelerationStructureKHR tlas,
                            const std::vector<std::array<float, 4>>& origins,
                            const std::vector<uint32_t>& rayFlags) {
    const uint32_t n = uint32_t(origins.size());
    Buffer in = gpu_.buffer(n * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    std::memcpy(in.mapped, origins.data(), n * 16);
    Buffer out =
        gpu_.buffer(VkDeviceSize(n) * 16 * rayFlags.size(), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    ai.descriptorPool = pool_;
    ai.descriptorSetCount = 1;
    ai.pSetLayouts = &setLayout_;
    VkDescriptorSet set;
    vkAllocateDescriptorSets(gpu_.device, &ai, &set);
    VkWriteDescriptorSetAccelerationStructureKHR as{
        VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET_ACCELERATION_STRUCTURE_KHR};
    as.accelerationStructureCount = 1;
    as.pAccelerationStructures = &tlas;
    VkDescriptorBufferInfo bi[2] = {{in.buffer, 0, VK_WHOLE_SIZE}, {out.buffer, 0, VK_WHOLE_SIZE}};
    VkWriteDescriptorSet w[3] = {};
    for (uint32_t k = 0; k < 3; ++k) {
      w[k] = {VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
      w[k].dstSet = set;
      w[k].dstBinding = k;
      w[k].descriptorCount = 1;
      w[k].descriptorType = k == 0 ? VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR
                                   : VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    }
    w[0].pNext = &as;
    w[1].pBufferInfo = &bi[0];
    w[2].pBufferInfo = &bi[1];
    vkUpdateDescriptorSets(gpu_.device, 3, w, 0, nullptr);
    const VkPipelineBindPoint point = stage_ == Stage::kCompute ? VK_PIPELINE_BIND_POINT_COMPUTE
                                      : stage_ == Stage::kVertex
                                          ? VK_PIPELINE_BIND_POINT_GRAPHICS
                                          : VK_PIPELINE_BIND_POINT_RAY_TRACING_KHR;
    VkCommandBuffer cb = gpu_.begin();
    vkCmdBindPipeline(cb, point, pipeline_);
    vkCmdBindDescriptorSets(cb, point, layout_, 0, 1, &set, 0, nullptr);
    for (size_t f = 0; f < rayFlags.size(); ++f) {
      const uint32_t push[2] = {rayFlags[f], uint32_t(f * n)};
      vkCmdPushConstants(cb, layout_, VK_SHADER_STAGE_ALL, 0, 8, push);
      if (stage_ == Stage::kCompute) {
        vkCmdDispatch(cb, (n + 63) / 64, 1, 1);
      } else if (stage_ == Stage::kVertex) {
        VkRenderingInfo ri{VK_STRUCTURE_TYPE_RENDERING_INFO};
        ri.renderArea = {{0, 0}, {1, 1}};
        ri.layerCount = 1;
        vkCmdBeginRendering(cb, &ri);
        vkCmdDraw(cb, n, 1, 0, 0);
        vkCmdEndRendering(cb);
      } else {
        VkStridedDeviceAddressRegionKHR none{};
        gpu_.CmdTraceRaysKHR(cb, &raygen_, &miss_, &hit_, &none, n, 1, 1);
      }
    }
    barrier2(cb, VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT, VK_ACCESS_2_SHADER_WRITE_BIT,
             VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
    gpu_.submit(cb);
    vkFreeDescriptorSets(gpu_.device, pool_, 1, &set);
    std::vector<Result> r(size_t(n) * rayFlags.size());
    std::memcpy(r.data(), out.mapped, r.size() * 16);
    return r;
  }

  VkResult moduleResult = VK_ERROR_UNKNOWN, pipelineResult = VK_ERROR_UNKNOWN;
  // With inlineModule: the stage's VkShaderModuleCreateInfo points at the
  // application's words again after pipeline creation.
  bool createInfoIntact = true;

 private:
  // raygen, miss, closest-hit and (optionally) any-hit; groups: raygen,
  // miss, one triangle hit group.
  void createTracingPipeline(bool anyHit, bool inlineModules) {
    struct Code {
      const uint32_t* words;
      size_t bytes;
      VkShaderStageFlagBits stage;
    };
    const Code code[] = {
        {kPipelineRgenSpv, sizeof(kPipelineRgenSpv), VK_SHADER_STAGE_RAYGEN_BIT_KHR},
        {kPipelineMissSpv, sizeof(kPipelineMissSpv), VK_SHADER_STAGE_MISS_BIT_KHR},
        {kPipelineChitSpv, sizeof(kPipelineChitSpv), VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR},
        {kPipelineAhitSpv, sizeof(kPipelineAhitSpv), VK_SHADER_STAGE_ANY_HIT_BIT_KHR}};
    const uint32_t stageCount = anyHit ? 4 : 3;
    std::vector<VkShaderModule> modules(stageCount);
    std::vector<VkPipelineShaderStageCreateInfo> stages(stageCount);
    std::vector<VkShaderModuleCreateInfo> infos(stageCount);
    moduleResult = VK_SUCCESS;
    for (uint32_t k = 0; k < stageCount; ++k) {
      VkShaderModuleCreateInfo& mi = infos[k];
      mi = {VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
      mi.codeSize = code[k].bytes;
      mi.pCode = code[k].words;
      stages[k] = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
      if (inlineModules) {
        stages[k].pNext = &mi;
      } else if (VkResult r = vkCreateShaderModule(gpu_.device, &mi, nullptr, &modules[k]);
                 r != VK_SUCCESS) {
        moduleResult = r;
      }
      stages[k].stage = code[k].stage;
      stages[k].module = modules[k];
      stages[k].pName = "main";
    }
    VkRayTracingShaderGroupCreateInfoKHR groups[3];
    for (auto& g : groups) {
      g = {VK_STRUCTURE_TYPE_RAY_TRACING_SHADER_GROUP_CREATE_INFO_KHR};
      g.generalShader = g.closestHitShader = g.anyHitShader = g.intersectionShader =
          VK_SHADER_UNUSED_KHR;
    }
    groups[0].type = groups[1].type = VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR;
    groups[0].generalShader = 0;
    groups[1].generalShader = 1;
    groups[2].type = VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR;
    groups[2].closestHitShader = 2;
    if (anyHit) groups[2].anyHitShader = 3;
    VkRayTracingPipelineCreateInfoKHR ri{VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR};
    // Micromaps apply to a pipeline only when it asks for them.
    ri.flags = VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT;
    ri.stageCount = stageCount;
    ri.pStages = stages.data();
    ri.groupCount = 3;
    ri.pGroups = groups;
    ri.maxPipelineRayRecursionDepth = 1;
    ri.layout = layout_;
    pipelineResult = gpu_.CreateRayTracingPipelinesKHR(gpu_.device, VK_NULL_HANDLE, VK_NULL_HANDLE,
                                                       1, &ri, nullptr, &pipeline_);
    for (VkShaderModule m : modules)
      if (m) vkDestroyShaderModule(gpu_.device, m, nullptr);
    if (pipelineResult == VK_SUCCESS) makeShaderBindingTable(3);
  }

  void makeShaderBindingTable(uint32_t groupCount = 1) {
    VkPhysicalDeviceRayTracingPipelinePropertiesKHR rt{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_PROPERTIES_KHR};
    VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &rt};
    vkGetPhysicalDeviceProperties2(gpu_.physical, &p2);
    const uint32_t handle = rt.shaderGroupHandleSize;
    const VkDeviceSize align = rt.shaderGroupBaseAlignment;
    // One group per base-aligned record: raygen, miss, hit.
    const VkDeviceSize record = (handle + align - 1) & ~(align - 1);
    Buffer sbt =
        gpu_.buffer(record * groupCount + align, VK_BUFFER_USAGE_SHADER_BINDING_TABLE_BIT_KHR);
    const VkDeviceAddress at = (sbt.address + align - 1) & ~(align - 1);
    std::vector<uint8_t> bytes(size_t(handle) * groupCount);
    gpu_.GetRayTracingShaderGroupHandlesKHR(gpu_.device, pipeline_, 0, groupCount, bytes.size(),
                                            bytes.data());
    for (uint32_t g = 0; g < groupCount; ++g)
      std::memcpy(sbt.mapped + (at - sbt.address) + g * record, bytes.data() + g * handle, handle);
    const VkDeviceSize stride = (handle + rt.shaderGroupHandleAlignment - 1) &
                                ~VkDeviceSize(rt.shaderGroupHandleAlignment - 1);
    raygen_ = {at, stride, stride};
    if (groupCount == 3) {
      miss_ = {at + record, stride, stride};
      hit_ = {at + 2 * record, stride, stride};
    }
  }

  Gpu& gpu_;
  Stage stage_;
  VkDescriptorSetLayout setLayout_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
  VkDescriptorPool pool_ = VK_NULL_HANDLE;
  VkStridedDeviceAddressRegionKHR raygen_{}, miss_{}, hit_{};
};

// A ray per sampled micro-triangle of each triangle of each instance, and
// what it must hit.
struct Probe {
  uint32_t instance, triangle, microIndex;
  double u, v;
};

std::vector<Probe> probes(std::mt19937& rng, uint32_t triangles, uint32_t level,
                          uint32_t perTriangle) {
  const uint32_t micro = 1u << (2 * level);
  std::vector<Probe> out;
  for (uint32_t i = 0; i < kInstances; ++i)
    for (uint32_t t = 0; t < triangles; ++t) {
      std::set<uint32_t> picks = {0, micro - 1};
      if (micro <= perTriangle)
        for (uint32_t m = 0; m < micro; ++m) picks.insert(m);
      while (picks.size() < std::min(micro, perTriangle)) picks.insert(rng() % micro);
      for (uint32_t m : picks) {
        const auto v = ommx::microTriangleVertices(m, level);
        out.push_back({i, t, m, (v[0].u + v[1].u + v[2].u) / 3, (v[0].v + v[1].v + v[2].v) / 3});
      }
    }
  return out;
}

std::vector<std::array<float, 4>> originsOf(const std::vector<Probe>& ps) {
  std::vector<std::array<float, 4>> o;
  for (const Probe& p : ps) {
    const auto tri = Scene::triangle(p.triangle);
    // position = v0 + u (v1 - v0) + v (v2 - v0), instance i moved 3i in y
    const double x = tri[0] + p.u * (tri[3] - tri[0]) + p.v * (tri[6] - tri[0]);
    const double y = tri[1] + p.u * (tri[4] - tri[1]) + p.v * (tri[7] - tri[1]) + 3.0 * p.instance;
    o.push_back({float(x), float(y), 1.0f, 0.0f});
  }
  return o;
}

// What the extension says the ray through `p` does.
ommx::CandidateOutcome expected(const Probe& p, const Attachment& a, const ommx::Micromap* m,
                                uint32_t rayFlags) {
  ommx::TriangleOpacity o;
  o.geometryOpaque = a.geometryOpaque;
  o.micromapAttached = a.micromapStructure && p.triangle < a.indicesInBuffer;
  if (!o.micromapAttached)
    return ommx::classifyTriangleCandidate(o, kInstanceFlags[p.instance], rayFlags);
  const uint32_t raw = a.indices[p.triangle];
  const uint32_t indexType = a.indexType == VK_INDEX_TYPE_UINT16   ? OMMX_INDEX_TYPE_UINT16
                             : a.indexType == VK_INDEX_TYPE_UINT32 ? OMMX_INDEX_TYPE_UINT32
                                                                   : OMMX_INDEX_TYPE_NONE;
  if (auto s = ommx::specialIndexState(raw, indexType))
    o.state = *s;
  else
    o.state = m->state(raw + a.baseTriangle, p.microIndex);
  return ommx::classifyTriangleCandidate(o, kInstanceFlags[p.instance], rayFlags);
}

// Compares every ray; returns the outcomes the rays were expected to have,
// so that a case can show it was not degenerate.
// What instance i's BLAS holds: its attachment and micromap.
struct InstanceTruth {
  const Attachment* attachment;
  const ommx::Micromap* micromap;
};

std::set<ommx::CandidateOutcome> expectRays(const std::vector<Probe>& ps,
                                            const std::vector<Tracer::Result>& got,
                                            const std::vector<InstanceTruth>& truth,
                                            const std::string& what) {
  const size_t n = ps.size();
  int failures = 0;
  std::set<ommx::CandidateOutcome> seen;
  for (size_t f = 0; f < std::size(kRayFlags); ++f)
    for (size_t k = 0; k < n && failures < 10; ++k) {
      const Probe& p = ps[k];
      const Tracer::Result& r = got[f * n + k];
      const InstanceTruth& t = truth[p.instance];
      const ommx::CandidateOutcome want = expected(p, *t.attachment, t.micromap, kRayFlags[f]);
      seen.insert(want);
      const bool hit =
          want == ommx::CandidateOutcome::kOpaque || want == ommx::CandidateOutcome::kNonOpaque;
      const uint32_t candidates = want == ommx::CandidateOutcome::kNonOpaque ? 1 : 0;
      const bool ok = r.committed == (hit ? 1u : 0u) && r.candidates == candidates &&
                      (!hit || (r.customIndex == kCustomIndexBase + p.instance &&
                                r.instancePrimitive == (p.instance << 16 | p.triangle)));
      if (!ok) {
        ++failures;
        ADD_FAILURE() << what << ": ray flags 0x" << std::hex << kRayFlags[f]
                      << " instance flags 0x" << kInstanceFlags[p.instance] << std::dec
                      << " triangle " << p.triangle << " micro-triangle " << p.microIndex
                      << ": expected " << ommx::toString(want) << ", got committed " << r.committed
                      << " candidates " << r.candidates << " custom index 0x" << std::hex
                      << r.customIndex << " instance/primitive 0x" << r.instancePrimitive;
      }
    }
  return seen;
}

// Every instance of one BLAS.
std::set<ommx::CandidateOutcome> expectRays(const std::vector<Probe>& ps,
                                            const std::vector<Tracer::Result>& got,
                                            const Attachment& a, const ommx::Micromap* m,
                                            const std::string& what) {
  return expectRays(ps, got, std::vector<InstanceTruth>(kInstances, {&a, m}), what);
}

class LayerTraversal : public LayerTest {};

// The conformance shape: 2- and 4-state at every level up to the maximum the
// layer reports, index types in turn, baseTriangle, special indices mixed in,
// every instance flag and ray flag combination.
TEST_F(LayerTraversal, EveryLevelFormatAndFlagCombination) {
  Tracer tracer(gpu());
  ASSERT_EQ(tracer.moduleResult, VK_SUCCESS);
  ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS);
  std::mt19937 rng(7);
  const std::vector<uint32_t> rayFlags(std::begin(kRayFlags), std::end(kRayFlags));
  for (uint32_t format : {1u, 2u})
    for (uint32_t level = 0; level <= 12; ++level) {
      const uint32_t triangles = level <= 8 ? 4 : 1;
      Attachment a;
      a.indexType = level % 3 == 0   ? VK_INDEX_TYPE_UINT32
                    : level % 3 == 1 ? VK_INDEX_TYPE_UINT16
                                     : VK_INDEX_TYPE_NONE_KHR;
      a.baseTriangle = a.indexType == VK_INDEX_TYPE_NONE_KHR ? 0 : level % 2;
      a.geometryOpaque = level % 4 == 1;
      const uint32_t micromapTriangles = triangles + a.baseTriangle;
      for (uint32_t t = 0; t < triangles; ++t) {
        if (a.indexType == VK_INDEX_TYPE_NONE_KHR) {
          a.indices.push_back(t);
          continue;
        }
        // The last triangle of small levels gets a special index in turn.
        if (triangles > 1 && t == triangles - 1) {
          const uint32_t special = 0xFFFFFFFFu - (level % 4);
          a.indices.push_back(a.indexType == VK_INDEX_TYPE_UINT16 ? special & 0xFFFF : special);
        } else {
          a.indices.push_back(triangles > 1 ? triangles - 2 - t : 0);  // reversed
        }
      }
      std::vector<std::pair<uint32_t, uint32_t>> tris(micromapTriangles, {level, format});
      Inputs in = makeInputs(rng, tris);
      const ommx::Micromap host = hostBuild(in);
      Gpu::Mm mm = gpuBuild(gpu(), in);
      Scene scene(gpu());
      AccelerationStructure blas =
          scene.blas(triangles, mm.handle, a,
                     VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT);
      AccelerationStructure tlas = scene.tlas(blas, level % 2 == 1);
      const std::vector<Probe> ps = probes(rng, triangles, level, 24);
      const auto got = tracer.trace(tlas.handle, originsOf(ps), rayFlags);
      const std::string what =
          std::string(format == 1 ? "2-state" : "4-state") + " level " + std::to_string(level);
      // Every outcome occurs in each case: the micromap's random states, the
      // instance overrides and the ray flags between them reach all four.
      EXPECT_EQ(expectRays(ps, got, a, &host, what).size(), 4u) << what;
      if (HasFailure()) return;
    }
}

// A null micromap with special indices only, and the micromap reached
// through a compacted copy, a deserialized copy, a cloned BLAS and a cloned
// TLAS whose sources are destroyed.
TEST_F(LayerTraversal, NullMicromapAndCopiesKeepTheirAnswers) {
  Tracer tracer(gpu());
  ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS);
  std::mt19937 rng(11);
  const std::vector<uint32_t> rayFlags(std::begin(kRayFlags), std::end(kRayFlags));
  {
    Attachment a;
    a.nullMicromap = true;
    a.indices = {0xFFFFFFFFu, 0xFFFFFFFEu, 0xFFFFFFFDu, 0xFFFFFFFCu};
    Scene scene(gpu());
    AccelerationStructure blas = scene.blas(4, VK_NULL_HANDLE, a, 0);
    AccelerationStructure tlas = scene.tlas(blas, false);
    const std::vector<Probe> ps = probes(rng, 4, 0, 1);
    expectRays(ps, tracer.trace(tlas.handle, originsOf(ps), rayFlags), a, nullptr, "null micromap");
  }
  const uint32_t level = 4;
  std::vector<std::pair<uint32_t, uint32_t>> tris(3, {level, 2u});
  Inputs in = makeInputs(rng, tris);
  const ommx::Micromap host = hostBuild(in);
  Gpu::Mm built = gpuBuild(gpu(), in);
  Attachment a;
  a.indices = {2, 0, 1};
  Scene scene(gpu());
  AccelerationStructure blas = scene.blas(3, built.handle, a, 0);
  AccelerationStructure tlas = scene.tlas(blas, false);
  const std::vector<Probe> ps = probes(rng, 3, level, 32);
  expectRays(ps, tracer.trace(tlas.handle, originsOf(ps), rayFlags), a, &host, "built");
  // The micromap compacted and deserialized: BLASes on the copies answer
  // the same.
  const uint64_t compactedSize =
      queryMicromap(gpu(), built, VK_QUERY_TYPE_MICROMAP_COMPACTED_SIZE_EXT);
  Gpu::Mm compacted = gpu().micromap(compactedSize);
  copyMicromap(gpu(), built, compacted, VK_COPY_MICROMAP_MODE_COMPACT_EXT);
  const Serialized bytes = serialize(gpu(), built);
  Gpu::Mm restored = gpu().micromap(built.size);
  deserialize(gpu(), bytes.buffer.address, restored);
  for (const Gpu::Mm* copy : {&compacted, &restored}) {
    AccelerationStructure b = scene.blas(3, copy->handle, a, 0);
    AccelerationStructure t = scene.tlas(b, false);
    expectRays(ps, tracer.trace(t.handle, originsOf(ps), rayFlags), a, &host,
               copy == &compacted ? "compacted micromap" : "deserialized micromap");
  }
  // Copies whose sources are gone: the copies' records stay theirs.
  AccelerationStructure blasCopy =
      scene.clone(blas, VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR);
  AccelerationStructure tlasOfCopy = scene.tlas(blasCopy, true);
  AccelerationStructure tlasCopy =
      scene.clone(tlasOfCopy, VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR);
  scene.destroy(tlasOfCopy);
  scene.destroy(blas);
  expectRays(ps, tracer.trace(tlasCopy.handle, originsOf(ps), rayFlags), a, &host,
             "cloned BLAS under a cloned TLAS");
}

// A BLAS updated with another micromap (ALLOW_OPACITY_MICROMAP_UPDATE)
// traverses with the new one; a TLAS mixing that BLAS with plain geometry
// (no micromap structure: the driver's own opacity, instance flags intact)
// and one whose index buffer ends early (the triangles past its end have no
// micromap) gets each instance's own answer.
TEST_F(LayerTraversal, UpdatesMixedInstancesAndShortIndexBuffers) {
  Tracer tracer(gpu());
  ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS);
  std::mt19937 rng(3);
  const std::vector<uint32_t> rayFlags(std::begin(kRayFlags), std::end(kRayFlags));
  const uint32_t level = 3;
  std::vector<std::pair<uint32_t, uint32_t>> tris(4, {level, 2u});
  Inputs first = makeInputs(rng, tris), second = makeInputs(rng, tris);
  const ommx::Micromap hostFirst = hostBuild(first), hostSecond = hostBuild(second);
  Gpu::Mm mmFirst = gpuBuild(gpu(), first), mmSecond = gpuBuild(gpu(), second);
  Attachment a;
  a.indices = {3, 2, 1, 0};
  const VkBuildAccelerationStructureFlagsKHR updatable =
      VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_UPDATE_BIT_KHR |
      VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_OPACITY_MICROMAP_UPDATE_EXT |
      VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT;
  Scene scene(gpu());
  AccelerationStructure blas = scene.blas(4, mmFirst.handle, a, updatable);
  scene.blas(4, mmSecond.handle, a, updatable, &blas);

  Attachment plain;
  plain.micromapStructure = false;
  plain.geometryOpaque = true;
  plain.indices.assign(4, 0);
  AccelerationStructure plainBlas = scene.blas(4, VK_NULL_HANDLE, plain, 0);
  Attachment shortIndices = a;
  shortIndices.indicesInBuffer = 2;
  AccelerationStructure shortBlas =
      scene.blas(4, mmFirst.handle, shortIndices,
                 VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT);
  std::vector<VkDeviceAddress> blasOf;
  std::vector<InstanceTruth> truth;
  for (uint32_t i = 0; i < kInstances; ++i) {
    if (i % 3 == 0) {
      blasOf.push_back(blas.address);
      truth.push_back({&a, &hostSecond});
    } else if (i % 3 == 1) {
      blasOf.push_back(plainBlas.address);
      truth.push_back({&plain, nullptr});
    } else {
      blasOf.push_back(shortBlas.address);
      truth.push_back({&shortIndices, &hostFirst});
    }
  }
  AccelerationStructure tlas = scene.tlas(blasOf, false);
  const std::vector<Probe> ps = probes(rng, 4, level, 16);
  const auto got = tracer.trace(tlas.handle, originsOf(ps), rayFlags);
  EXPECT_EQ(expectRays(ps, got, truth, "mixed").size(), 4u);
}

// The conformance shape for ray tracing pipelines through the layer:
// traceRayEXT with every ray flag set (0x400 given dynamically) over every
// instance flag combination; the application's any-hit runs exactly for
// the candidates that are non-opaque after the rules, closest-hit and miss
// see the flags the application traced with and its custom index; a hit
// group without any-hit accepts those candidates.
TEST_F(LayerTraversal, RayTracingPipelinesRunAnyHitOnlyWhereTheRulesSay) {
  std::mt19937 rng(17);
  const std::vector<uint32_t> rayFlags(std::begin(kRayFlags), std::end(kRayFlags));
  for (uint32_t format : {1u, 2u}) {
    const uint32_t level = format == 1 ? 3 : 5;
    std::vector<std::pair<uint32_t, uint32_t>> tris(4, {level, format});
    Inputs in = makeInputs(rng, tris);
    const ommx::Micromap host = hostBuild(in);
    Gpu::Mm mm = gpuBuild(gpu(), in);
    Attachment a;
    a.indexType = VK_INDEX_TYPE_UINT16;
    a.indices = {2, 0xFFFD, 1, 0};
    Scene scene(gpu());
    AccelerationStructure blas = scene.blas(
        4, mm.handle, a, VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT);
    AccelerationStructure tlas = scene.tlas(blas, false);
    const std::vector<Probe> ps = probes(rng, 4, level, 16);
    // The last variant gives every stage its module inline.
    const std::pair<Stage, bool> variants[] = {{Stage::kPipeline, false},
                                               {Stage::kPipelineWithoutAnyHit, false},
                                               {Stage::kPipeline, true}};
    for (auto [stage, inlineModules] : variants) {
      const bool anyHit = stage == Stage::kPipeline;
      const std::string what = std::string(format == 1 ? "2-state" : "4-state") +
                               (anyHit ? ", application any-hit" : ", no any-hit") +
                               (inlineModules ? ", inline modules" : "");
      Tracer tracer(gpu(), stage, inlineModules);
      ASSERT_EQ(tracer.moduleResult, VK_SUCCESS) << what;
      ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS) << what;
      const auto got = tracer.trace(tlas.handle, originsOf(ps), rayFlags);
      const size_t n = ps.size();
      int failures = 0;
      std::set<ommx::CandidateOutcome> seen;
      for (size_t f = 0; f < rayFlags.size(); ++f)
        for (size_t k = 0; k < n && failures < 10; ++k) {
          const Probe& p = ps[k];
          const Tracer::Result& r = got[f * n + k];
          const ommx::CandidateOutcome want = expected(p, a, &host, rayFlags[f]);
          seen.insert(want);
          const bool hit =
              want == ommx::CandidateOutcome::kOpaque || want == ommx::CandidateOutcome::kNonOpaque;
          const uint32_t anyHits = anyHit && want == ommx::CandidateOutcome::kNonOpaque ? 1 : 0;
          const bool ok = (r.committed & 1u) == (hit ? 1u : 0u) &&
                          (r.committed >> 1) == rayFlags[f] && r.candidates == anyHits &&
                          (!hit || (r.customIndex == kCustomIndexBase + p.instance &&
                                    r.instancePrimitive == (p.instance << 16 | p.triangle)));
          if (!ok) {
            ++failures;
            ADD_FAILURE() << what << ": ray flags 0x" << std::hex << rayFlags[f]
                          << " instance flags 0x" << kInstanceFlags[p.instance] << std::dec
                          << " triangle " << p.triangle << " micro-triangle " << p.microIndex
                          << ": expected " << ommx::toString(want) << ", got committed "
                          << (r.committed & 1u) << " incoming flags 0x" << std::hex
                          << (r.committed >> 1) << std::dec << " any-hits " << r.candidates
                          << " custom index 0x" << std::hex << r.customIndex;
          }
        }
      EXPECT_EQ(seen.size(), 4u) << what;
      if (HasFailure()) return;
    }
  }
}

// On a driver not known to keep unknown ray-flag bits (simulated: lavapipe
// does keep them, and no other test sees the message), the first ray
// tracing pipeline through the layer says what may be lost, once per device.
TEST_F(LayerTraversal, DriversNotKnownToKeepRayFlagBitsAreWarnedOnce) {
  setenv("OMMX_LAYER_DRIVER_KEEPS_RAY_FLAG_BITS", "0", 1);
  Gpu other;
  unsetenv("OMMX_LAYER_DRIVER_KEEPS_RAY_FLAG_BITS");
  ASSERT_TRUE(other.error.empty()) << other.error;
  for (int i = 0; i < 2; ++i) {
    Tracer tracer(other, Stage::kPipeline);
    ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS);
  }
  std::lock_guard lock(gMessagesMutex);
  ASSERT_EQ(gMessages.size(), 1u);
  EXPECT_NE(gMessages[0].find("this driver is not known to keep them"), std::string::npos)
      << gMessages[0];
  gMessages.clear();
}

// A module the pass cannot lower never reaches the driver half-lowered:
// the pipeline made from it fails with a Vulkan error, and the message
// (naming the call, the stage and the refused instruction) reaches the
// application's debug messenger.
TEST_F(LayerTraversal, AModuleThatCannotBeLoweredFailsPipelineCreation) {
  std::vector<uint32_t> words(kLayerTraceSpv, kLayerTraceSpv + std::size(kLayerTraceSpv));
  // The last instruction (OpFunctionEnd) claims more words than remain.
  words.back() = (0x40u << 16) | (words.back() & 0xFFFFu);
  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = words.size() * 4;
  mi.pCode = words.data();
  VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  VkPipelineLayout layout;
  vkCreatePipelineLayout(gpu().device, &pli, nullptr, &layout);
  // As a VkShaderModule, and inline in the stage (no module).
  for (bool inlineModule : {false, true}) {
    SCOPED_TRACE(inlineModule ? "inline module" : "VkShaderModule");
    VkShaderModule module = VK_NULL_HANDLE;
    if (!inlineModule) {
      ASSERT_EQ(vkCreateShaderModule(gpu().device, &mi, nullptr, &module), VK_SUCCESS)
          << "the handle exists; what fails is the pipeline";
    }
    VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
    ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO, inlineModule ? &mi : nullptr};
    ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
    ci.stage.module = module;
    ci.stage.pName = "main";
    ci.layout = layout;
    VkPipeline pipeline = reinterpret_cast<VkPipeline>(uint64_t(1));
    EXPECT_EQ(vkCreateComputePipelines(gpu().device, VK_NULL_HANDLE, 1, &ci, nullptr, &pipeline),
              VK_ERROR_UNKNOWN);
    EXPECT_EQ(pipeline, VK_NULL_HANDLE);
    EXPECT_EQ(mi.pCode, words.data());
    if (module) vkDestroyShaderModule(gpu().device, module, nullptr);
    std::lock_guard lock(gMessagesMutex);
    ASSERT_EQ(gMessages.size(), 1u);
    EXPECT_NE(
        gMessages[0].find("vkCreateComputePipelines: pCreateInfos[0].pStages[0]: error: word"),
        std::string::npos)
        << gMessages[0];
    gMessages.clear();
  }
  vkDestroyPipelineLayout(gpu().device, layout, nullptr);
}

// Structures placed in a page that is then made read-only: the layer must
// never write to what the application passes (its inputs are const; they may
// live in read-only memory or be read by other threads during the call).
class ReadOnlyPage {
 public:
  ReadOnlyPage() {
    page_ = mmap(nullptr, kSize, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  }
  ~ReadOnlyPage() { munmap(page_, kSize); }
  template <class T>
  T* put(const T& value) {
    used_ = (used_ + 15) & ~size_t(15);
    auto* p = reinterpret_cast<T*>(static_cast<char*>(page_) + used_);
    std::memcpy(static_cast<void*>(p), &value, sizeof value);
    used_ += sizeof value;
    return p;
  }
  bool seal() { return mprotect(page_, kSize, PROT_READ) == 0; }

 private:
  static constexpr size_t kSize = 1 << 16;
  void* page_ = nullptr;
  size_t used_ = 0;
};

// Every call in which the layer changes what the driver sees of a chain:
// memory allocation (the device-address flag), a pipeline whose stage
// carries a lowered module inline, device creation (the micromap feature
// removed, the prerequisites enabled), a BLAS build with a micromap and a
// render pass with micromap stages in a dependency's VkMemoryBarrier2. All
// succeed with the application's structures read-only (before the layer
// copied chains, each of these wrote to them).
TEST_F(LayerTraversal, ApplicationStructuresAreNeverWritten) {
  ReadOnlyPage ro;
  Gpu& g = gpu();
  VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO};
  VkMemoryAllocateInfo alloc{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, ro.put(flags), 4096, 0};
  const VkMemoryAllocateInfo* roAlloc = ro.put(alloc);

  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = sizeof(kLayerTraceSpv);
  mi.pCode = kLayerTraceSpv;
  VkDescriptorSetLayout setLayout;
  VkPipelineLayout layout;
  createTraceLayout(g.device, setLayout, layout);
  VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO, ro.put(mi)};
  ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  ci.stage.pName = "main";
  ci.layout = layout;
  const VkComputePipelineCreateInfo* roCompute = ro.put(ci);

  // A second device on the same GPU, its features read-only and without
  // bufferDeviceAddress, which the layer must enable in a copy.
  VkPhysicalDeviceOpacityMicromapFeaturesEXT omm{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT};
  omm.micromap = VK_TRUE;
  VkPhysicalDeviceAccelerationStructureFeaturesKHR as{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR, ro.put(omm)};
  as.accelerationStructure = VK_TRUE;
  VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
                                       ro.put(as)};
  f12.bufferDeviceAddress = VK_TRUE;  // the acceleration-structure feature requires it
  f12.storageBuffer8BitAccess = VK_FALSE;
  const char* extensions[] = {VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME,
                              VK_KHR_DEFERRED_HOST_OPERATIONS_EXTENSION_NAME,
                              VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME};
  const float priority = 1.0f;
  VkDeviceQueueCreateInfo qi{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  qi.queueCount = 1;
  qi.pQueuePriorities = &priority;
  VkDeviceCreateInfo di{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO, ro.put(f12)};
  di.queueCreateInfoCount = 1;
  di.pQueueCreateInfos = &qi;
  di.enabledExtensionCount = 3;
  di.ppEnabledExtensionNames = extensions;
  const VkDeviceCreateInfo* roDevice = ro.put(di);

  // A BLAS size query whose triangles chain holds the micromap structure.
  VkAccelerationStructureTrianglesOpacityMicromapEXT tri{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT};
  tri.indexType = VK_INDEX_TYPE_NONE_KHR;
  VkAccelerationStructureGeometryKHR geometry{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR};
  geometry.geometryType = VK_GEOMETRY_TYPE_TRIANGLES_KHR;
  geometry.geometry.triangles = {
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_TRIANGLES_DATA_KHR, ro.put(tri)};
  geometry.geometry.triangles.vertexFormat = VK_FORMAT_R32G32B32_SFLOAT;
  geometry.geometry.triangles.vertexStride = 12;
  geometry.geometry.triangles.maxVertex = 2;
  geometry.geometry.triangles.indexType = VK_INDEX_TYPE_NONE_KHR;
  VkAccelerationStructureBuildGeometryInfoKHR build{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR};
  build.type = VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR;
  build.mode = VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR;
  build.geometryCount = 1;
  build.pGeometries = ro.put(geometry);
  const VkAccelerationStructureBuildGeometryInfoKHR* roBuild = ro.put(build);

  // A render pass whose dependency carries micromap stages in a chained
  // VkMemoryBarrier2 (translated for the driver).
  VkMemoryBarrier2 barrier{VK_STRUCTURE_TYPE_MEMORY_BARRIER_2};
  barrier.srcStageMask = VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT;
  barrier.srcAccessMask = VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT;
  barrier.dstStageMask = VK_PIPELINE_STAGE_2_FRAGMENT_SHADER_BIT;
  barrier.dstAccessMask = VK_ACCESS_2_SHADER_READ_BIT;
  VkSubpassDependency2 dependency{VK_STRUCTURE_TYPE_SUBPASS_DEPENDENCY_2, ro.put(barrier)};
  dependency.srcSubpass = VK_SUBPASS_EXTERNAL;
  dependency.dstSubpass = 0;
  VkSubpassDescription2 subpass{VK_STRUCTURE_TYPE_SUBPASS_DESCRIPTION_2};
  subpass.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
  VkRenderPassCreateInfo2 rp{VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO_2};
  rp.subpassCount = 1;
  rp.pSubpasses = ro.put(subpass);
  rp.dependencyCount = 1;
  rp.pDependencies = ro.put(dependency);
  const VkRenderPassCreateInfo2* roRenderPass = ro.put(rp);
  ASSERT_TRUE(ro.seal());

  VkRenderPass renderPass = VK_NULL_HANDLE;
  EXPECT_EQ(vkCreateRenderPass2(g.device, roRenderPass, nullptr, &renderPass), VK_SUCCESS);
  vkDestroyRenderPass(g.device, renderPass, nullptr);

  VkDeviceMemory memory = VK_NULL_HANDLE;
  EXPECT_EQ(vkAllocateMemory(g.device, roAlloc, nullptr, &memory), VK_SUCCESS);
  vkFreeMemory(g.device, memory, nullptr);
  VkPipeline pipeline = VK_NULL_HANDLE;
  EXPECT_EQ(vkCreateComputePipelines(g.device, VK_NULL_HANDLE, 1, roCompute, nullptr, &pipeline),
            VK_SUCCESS);
  vkDestroyPipeline(g.device, pipeline, nullptr);
  vkDestroyPipelineLayout(g.device, layout, nullptr);
  vkDestroyDescriptorSetLayout(g.device, setLayout, nullptr);
  VkDevice second = VK_NULL_HANDLE;
  EXPECT_EQ(vkCreateDevice(g.physical, roDevice, nullptr, &second), VK_SUCCESS);
  if (second) vkDestroyDevice(second, nullptr);
  auto sizesOf = reinterpret_cast<PFN_vkGetAccelerationStructureBuildSizesKHR>(
      vkGetDeviceProcAddr(g.device, "vkGetAccelerationStructureBuildSizesKHR"));
  VkAccelerationStructureBuildSizesInfoKHR sizes{
      VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR};
  const uint32_t primitives = 1;
  sizesOf(g.device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, roBuild, &primitives, &sizes);
  EXPECT_GT(sizes.accelerationStructureSize, 0u);
}

// The same rays from a vertex shader (rasterizer discard) and from a
// ray-generation shader: every stage's ray queries see micromaps. The vertex
// stage also with its module inline (graphics pipeline libraries or
// maintenance5: no VkShaderModule), lowered at pipeline creation, the
// application's create info left as it was.
TEST_F(LayerTraversal, VertexAndRayGenerationShadersSeeMicromaps) {
  std::mt19937 rng(5);
  const uint32_t level = 3;
  std::vector<std::pair<uint32_t, uint32_t>> tris(2, {level, 2u});
  Inputs in = makeInputs(rng, tris);
  const ommx::Micromap host = hostBuild(in);
  Gpu::Mm mm = gpuBuild(gpu(), in);
  Attachment a;
  a.indexType = VK_INDEX_TYPE_UINT16;
  a.indices = {1, 0xFFFE};
  Scene scene(gpu());
  AccelerationStructure blas = scene.blas(2, mm.handle, a, 0);
  AccelerationStructure tlas = scene.tlas(blas, false);
  const std::vector<Probe> ps = probes(rng, 2, level, 64);
  const std::vector<uint32_t> rayFlags(std::begin(kRayFlags), std::end(kRayFlags));
  const std::pair<Stage, bool> variants[] = {
      {Stage::kVertex, false}, {Stage::kRaygen, false}, {Stage::kVertex, true}};
  for (auto [stage, inlineModule] : variants) {
    Tracer tracer(gpu(), stage, inlineModule);
    ASSERT_EQ(tracer.moduleResult, VK_SUCCESS);
    ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS);
    EXPECT_TRUE(tracer.createInfoIntact);
    const std::set<ommx::CandidateOutcome> seen =
        expectRays(ps, tracer.trace(tlas.handle, originsOf(ps), rayFlags), a, &host,
                   inlineModule              ? "inline vertex module"
                   : stage == Stage::kVertex ? "vertex shader"
                                             : "ray-generation shader");
    EXPECT_GE(seen.size(), 3u) << "the rays should meet opaque, non-opaque and ignored candidates";
  }
  // A compute stage: lavapipe (Mesa 25.0.7) crashes dispatching a ray-query
  // compute pipeline whose module came inline, with or without the ommx
  // layer, so only its creation is checked: accepted, create info restored.
  Tracer compute(gpu(), Stage::kCompute, /*inlineModule=*/true);
  EXPECT_EQ(compute.pipelineResult, VK_SUCCESS);
  EXPECT_TRUE(compute.createInfoIntact);
}

}  // namespace
