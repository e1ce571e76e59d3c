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
#include "kLayerTraceSpv.h"
#include "messages.h"
#include "ommx/core/opacity_rules.h"  // oracle only
#include "traversal.h"

namespace {
using namespace ommx_layer_test;

class LayerTraversal : public LayerTest {};

// The conformance shape: 2- and 4-state at every level up to the maximum the
// layer reports, index types in turn, baseTriangle, special indices mixed in,
// every instance flag and ray flag combination.
TEST_F(LayerTraversal, EveryLevelFormatAndFlagCombination) {
  Tracer tracer(gpu());
  ASSERT_EQ(tracer.moduleResult, VK_SUCCESS);
  ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS);
  std::mt19937 rng(7);
  for (uint32_t format : {1u, 2u})
    for (uint32_t level = 0; level <= 12; ++level) {
      const std::string what =
          std::string(format == 1 ? "2-state" : "4-state") + " level " + std::to_string(level);
      // Every outcome occurs in each case: the micromap's random states, the
      // instance overrides and the ray flags between them reach all four.
      EXPECT_EQ(traceConformanceCase(gpu(), tracer, rng, format, level, 24, what).size(), 4u)
          << what;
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
  expectMessage(
      "pGeometries[0]: the micromap index buffer holds 2 of the 4 indices the geometry needs");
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
      const std::set<ommx::CandidateOutcome> seen = expectPipelineRays(
          ps, tracer.trace(tlas.handle, originsOf(ps), rayFlags), a, &host, anyHit, what);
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
