// What the layer's traversal tests share (test-only, never installed): the
// conformance shape's scene (micromaps attached to BLAS geometry, one
// instance per instance-flag combination), the Tracer that runs an
// application's trace shader through the layer in one stage, the probes (a
// ray per sampled micro-triangle centroid) and the ray-by-ray comparison
// with ommx core's rules, the oracle. The Vulkan path uses no ommx code.
#pragma once

#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

#include <array>
#include <cstddef>
#include <cstring>
#include <random>
#include <set>
#include <sstream>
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

namespace ommx_layer_test {

inline constexpr uint32_t kCustomIndexBase = 0x00ABC0;  // the application's custom indices

// The instance flags of the conformance tests' instances, one instance each.
inline constexpr uint32_t kInstanceFlags[] = {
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
inline constexpr uint32_t kInstances = std::size(kInstanceFlags);

// Ray flags: each opacity flag alone and with ForceOpacityMicromap2State,
// and TerminateOnFirstHit.
inline constexpr uint32_t kForce2State = 0x400;
inline constexpr uint32_t kRayFlags[] = {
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
// `pushBytes` of push constants (8; 16 with the origins' address), visible
// to every stage.
inline void createTraceLayout(VkDevice device, VkDescriptorSetLayout& setLayout,
                              VkPipelineLayout& layout, uint32_t pushBytes = 8) {
  VkDescriptorSetLayoutBinding b[3] = {
      {0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, 1, VK_SHADER_STAGE_ALL},
      {1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_ALL},
      {2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_ALL}};
  VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  li.bindingCount = 3;
  li.pBindings = b;
  vkCreateDescriptorSetLayout(device, &li, nullptr, &setLayout);
  VkPushConstantRange range{VK_SHADER_STAGE_ALL, 0, pushBytes};
  VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pli.setLayoutCount = 1;
  pli.pSetLayouts = &setLayout;
  pli.pushConstantRangeCount = 1;
  pli.pPushConstantRanges = &range;
  vkCreatePipelineLayout(device, &pli, nullptr, &layout);
}

// One module's words and the entry point a stage takes from it.
struct Code {
  const uint32_t* words = nullptr;
  size_t bytes = 0;
  const char* entry = "main";
  bool empty() const { return words == nullptr; }
};
template <size_t N>
Code code(const uint32_t (&words)[N], const char* entry = "main") {
  return {words, sizeof words, entry};
}

// The modules a Tracer runs and the interface they were written for; empty
// modules are the harness's own (tests/layer/shaders/trace.*, pipeline.*,
// spirv-opt -O).
struct TraceShaders {
  Code trace;                   // the compute, vertex or ray-generation (ray query) stage
  Code rgen, miss, chit, ahit;  // the ray tracing pipeline's stages
  // Bytes from one origin to the next: 16 (vec4) or 12 (a scalar-layout
  // uvec3 of the coordinates' bits).
  uint32_t originStride = 16;
  // The push constants carry the origins' device address after the flags
  // and base (16 bytes), which the shader reads through a buffer_reference.
  bool pushOriginsAddress = false;
  // The compute stage is specialized: constant 0 the cull mask (0xFF),
  // 1 the ray's tMax (10.0), 2 the workgroup width (64). The module's
  // defaults (mask 0, tMax 0.5, width 1) would miss every triangle or
  // leave rays untraced.
  bool specialized = false;
};

class Tracer {
 public:
  struct Result {
    uint32_t committed, candidates, customIndex, instancePrimitive;
  };

  // `inlineModule` (compute and vertex): the stage carries its module inline
  // (no vkCreateShaderModule; the create info in the stage's pNext).
  // `shaders`: the modules (by default the harness's own). On a
  // framework-style Gpu, ray tracing pipelines give their flags in a
  // VkPipelineCreateFlags2CreateInfoKHR.
  explicit Tracer(Gpu& gpu, Stage stage = Stage::kCompute, bool inlineModule = false,
                  const TraceShaders& shaders = {})
      : gpu_(gpu), stage_(stage), shaders_(shaders) {
    createTraceLayout(gpu.device, setLayout_, layout_, shaders.pushOriginsAddress ? 16 : 8);
    Code trace = shaders.trace;
    if (trace.empty())
      trace = stage == Stage::kCompute  ? code(kLayerTraceSpv)
              : stage == Stage::kVertex ? code(kLayerTraceVertSpv)
                                        : code(kLayerTraceRgenSpv);
    VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    mi.codeSize = trace.bytes;
    mi.pCode = trace.words;
    VkShaderModule module = VK_NULL_HANDLE;
    if (inlineModule)
      moduleResult = VK_SUCCESS;  // there is no module
    else if (stage != Stage::kPipeline && stage != Stage::kPipelineWithoutAnyHit)
      moduleResult = vkCreateShaderModule(gpu.device, &mi, nullptr, &module);
    VkPipelineShaderStageCreateInfo si{VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    si.module = module;
    si.pName = trace.entry;
    // The specialization of TraceShaders::specialized.
    struct Constants {
      uint32_t mask = 0xFF;
      float tMax = 10.0f;
      uint32_t width = 64;
    } constants;
    const VkSpecializationMapEntry entries[] = {{0, offsetof(Constants, mask), 4},
                                                {1, offsetof(Constants, tMax), 4},
                                                {2, offsetof(Constants, width), 4}};
    const VkSpecializationInfo specialization{3, entries, sizeof constants, &constants};
    if (shaders.specialized) si.pSpecializationInfo = &specialization;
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
    const uint32_t stride = shaders_.originStride;
    Buffer in = gpu_.buffer(VkDeviceSize(n) * stride, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    for (uint32_t k = 0; k < n; ++k) std::memcpy(in.mapped + k * stride, origins[k].data(), stride);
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
      uint32_t push[4] = {rayFlags[f], uint32_t(f * n), uint32_t(in.address),
                          uint32_t(in.address >> 32)};
      vkCmdPushConstants(cb, layout_, VK_SHADER_STAGE_ALL, 0, shaders_.pushOriginsAddress ? 16 : 8,
                         push);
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

  Stage stage() const { return stage_; }

  VkResult moduleResult = VK_ERROR_UNKNOWN, pipelineResult = VK_ERROR_UNKNOWN;
  // With inlineModule: the stage's VkShaderModuleCreateInfo points at the
  // application's words again after pipeline creation.
  bool createInfoIntact = true;

 private:
  // raygen, miss, closest-hit and (optionally) any-hit; groups: raygen,
  // miss, one triangle hit group.
  void createTracingPipeline(bool anyHit, bool inlineModules) {
    const auto pick = [](const Code& given, const Code& own) {
      return given.empty() ? own : given;
    };
    const Code code[] = {pick(shaders_.rgen, ommx_layer_test::code(kPipelineRgenSpv)),
                         pick(shaders_.miss, ommx_layer_test::code(kPipelineMissSpv)),
                         pick(shaders_.chit, ommx_layer_test::code(kPipelineChitSpv)),
                         pick(shaders_.ahit, ommx_layer_test::code(kPipelineAhitSpv))};
    const VkShaderStageFlagBits stageOf[] = {
        VK_SHADER_STAGE_RAYGEN_BIT_KHR, VK_SHADER_STAGE_MISS_BIT_KHR,
        VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, VK_SHADER_STAGE_ANY_HIT_BIT_KHR};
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
      stages[k].stage = stageOf[k];
      stages[k].module = modules[k];
      stages[k].pName = code[k].entry;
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
    // Micromaps apply to a pipeline only when it asks for them; framework
    // style, in the maintenance5 structure (ri.flags then ignored).
    ri.flags = VK_PIPELINE_CREATE_RAY_TRACING_OPACITY_MICROMAP_BIT_EXT;
    const ommx::vk5::PipelineCreateFlags2CreateInfo flags2{
        ommx::vk5::kStructureTypePipelineCreateFlags2CreateInfo, nullptr,
        ommx::vk5::kPipelineCreate2RayTracingOpacityMicromap};
    if (gpu_.options().framework) {
      ri.pNext = &flags2;
      ri.flags = 0;
    }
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
  TraceShaders shaders_;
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

inline std::vector<Probe> probes(std::mt19937& rng, uint32_t triangles, uint32_t level,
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

inline std::vector<std::array<float, 4>> originsOf(const std::vector<Probe>& ps) {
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
inline ommx::CandidateOutcome expected(const Probe& p, const Attachment& a, const ommx::Micromap* m,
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

// What instance i's BLAS holds: its attachment and micromap.
struct InstanceTruth {
  const Attachment* attachment;
  const ommx::Micromap* micromap;
};

// Walks every ray (kRayFlags in turn over the probes), reporting at most 10
// failures: `wrong(r, p, want, rayFlags)` says what result `r` shows that the
// rules (`want`) do not, empty when it is right. Returns the outcomes the
// rays were expected to have.
template <class Wrong>
std::set<ommx::CandidateOutcome> compareRays(const std::vector<Probe>& ps,
                                             const std::vector<Tracer::Result>& got,
                                             const std::vector<InstanceTruth>& truth,
                                             const std::string& what, Wrong wrong) {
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
      const std::string gotWhat = wrong(r, p, want, kRayFlags[f]);
      if (gotWhat.empty()) continue;
      ++failures;
      ADD_FAILURE() << what << ": ray flags 0x" << std::hex << kRayFlags[f] << " instance flags 0x"
                    << kInstanceFlags[p.instance] << std::dec << " triangle " << p.triangle
                    << " micro-triangle " << p.microIndex << ": expected " << ommx::toString(want)
                    << ", got " << gotWhat;
    }
  return seen;
}

inline bool isHit(ommx::CandidateOutcome o) {
  return o == ommx::CandidateOutcome::kOpaque || o == ommx::CandidateOutcome::kNonOpaque;
}

// A hit reports the instance's custom index and its instance and primitive.
inline bool hitIndicesRight(const Tracer::Result& r, const Probe& p) {
  return r.customIndex == kCustomIndexBase + p.instance &&
         r.instancePrimitive == (p.instance << 16 | p.triangle);
}

// Compares every ray of a compute or graphics stage; returns the outcomes
// the rays were expected to have, so that a case can show it was not
// degenerate.
inline std::set<ommx::CandidateOutcome> expectRays(const std::vector<Probe>& ps,
                                                   const std::vector<Tracer::Result>& got,
                                                   const std::vector<InstanceTruth>& truth,
                                                   const std::string& what) {
  return compareRays(
      ps, got, truth, what,
      [](const Tracer::Result& r, const Probe& p, ommx::CandidateOutcome want,
         uint32_t) -> std::string {
        const bool hit = isHit(want);
        const uint32_t candidates = want == ommx::CandidateOutcome::kNonOpaque ? 1 : 0;
        if (r.committed == (hit ? 1u : 0u) && r.candidates == candidates &&
            (!hit || hitIndicesRight(r, p)))
          return "";
        std::ostringstream s;
        s << "committed " << r.committed << " candidates " << r.candidates << " custom index 0x"
          << std::hex << r.customIndex << " instance/primitive 0x" << r.instancePrimitive;
        return s.str();
      });
}

// Every instance of one BLAS.
inline std::set<ommx::CandidateOutcome> expectRays(const std::vector<Probe>& ps,
                                                   const std::vector<Tracer::Result>& got,
                                                   const Attachment& a, const ommx::Micromap* m,
                                                   const std::string& what) {
  return expectRays(ps, got, std::vector<InstanceTruth>(kInstances, {&a, m}), what);
}

// The same for a ray tracing pipeline (Stage::kPipeline*), whose results
// say more: closest-hit or miss saw the flags traced with (every value of
// kRayFlags in turn), and the application's any-hit (`anyHit`) ran exactly
// for the candidates that are non-opaque after the rules.
inline std::set<ommx::CandidateOutcome> expectPipelineRays(const std::vector<Probe>& ps,
                                                           const std::vector<Tracer::Result>& got,
                                                           const Attachment& a,
                                                           const ommx::Micromap* m, bool anyHit,
                                                           const std::string& what) {
  return compareRays(
      ps, got, std::vector<InstanceTruth>(kInstances, {&a, m}), what,
      [anyHit](const Tracer::Result& r, const Probe& p, ommx::CandidateOutcome want,
               uint32_t rayFlags) -> std::string {
        const bool hit = isHit(want);
        const uint32_t anyHits = anyHit && want == ommx::CandidateOutcome::kNonOpaque ? 1 : 0;
        if ((r.committed & 1u) == (hit ? 1u : 0u) && (r.committed >> 1) == rayFlags &&
            r.candidates == anyHits && (!hit || hitIndicesRight(r, p)))
          return "";
        std::ostringstream s;
        s << "committed " << (r.committed & 1u) << " incoming flags 0x" << std::hex
          << (r.committed >> 1) << std::dec << " any-hits " << r.candidates << " custom index 0x"
          << std::hex << r.customIndex;
        return s.str();
      });
}

// One case of the conformance shape: a micromap of `format` (1: 2-state,
// 2: 4-state) at `level` built on the GPU, four triangles up to level 8 (one
// above), the index type by level in turn (UINT32, UINT16, NONE),
// baseTriangle, the last triangle's index special, the geometry opaque every
// fourth level, the TLAS's instances as an array of pointers at odd levels;
// `probesPerTriangle` rays per triangle and instance, every ray flag set,
// each ray compared with the rules (expectRays, or expectPipelineRays for
// a ray tracing pipeline). Returns the outcomes the rays were
// expected to have, so that a caller can show the case was not degenerate.
inline std::set<ommx::CandidateOutcome> traceConformanceCase(Gpu& gpu, Tracer& tracer,
                                                             std::mt19937& rng, uint32_t format,
                                                             uint32_t level,
                                                             uint32_t probesPerTriangle,
                                                             const std::string& what) {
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
  Gpu::Mm mm = gpuBuild(gpu, in);
  Scene scene(gpu);
  AccelerationStructure blas = scene.blas(
      triangles, mm.handle, a, VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_DISABLE_OPACITY_MICROMAPS_EXT);
  AccelerationStructure tlas = scene.tlas(blas, level % 2 == 1);
  const std::vector<Probe> ps = probes(rng, triangles, level, probesPerTriangle);
  const std::vector<uint32_t> rayFlags(std::begin(kRayFlags), std::end(kRayFlags));
  const auto got = tracer.trace(tlas.handle, originsOf(ps), rayFlags);
  if (tracer.stage() == Stage::kPipeline || tracer.stage() == Stage::kPipelineWithoutAnyHit)
    return expectPipelineRays(ps, got, a, &host, tracer.stage() == Stage::kPipeline, what);
  return expectRays(ps, got, a, &host, what);
}

}  // namespace ommx_layer_test
