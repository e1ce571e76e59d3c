// The raw-Vulkan harness of the layer tests (test-only, never installed):
// one instance and device per test with VK_LAYER_OMMX_opacity_micromap
// loaded from the build tree and the Khronos validation layer
// (synchronization validation on) below it; any validation message fails
// the test. ommx core appears only as the oracle of expected results.
#pragma once

#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "ommx/core/micromap.h"         // oracle only
#include "ommx/core/vk_maintenance5.h"  // structures newer than the packaged headers
#include "rawvk/basics.h"               // Vulkan alone: the start-up chores an application repeats

namespace ommx_layer_test {

#define VK_CHECK(expr)                  \
  do {                                  \
    VkResult r_ = (expr);               \
    ASSERT_EQ(r_, VK_SUCCESS) << #expr; \
  } while (0)

inline constexpr const char* kOmmLayer = "VK_LAYER_OMMX_opacity_micromap";
inline constexpr const char* kValidation = rawvk::kValidationLayer;

inline std::mutex gMessagesMutex;
inline std::vector<std::string> gMessages;

// How a test's device is made. The default is the harness's own device.
struct GpuOptions {
  // Enable VK_EXT_opacity_micromap and its feature.
  bool micromap = true;
  // Shader features modules of real toolchains need: scalarBlockLayout,
  // shaderInt8/16/64, 8- and 16-bit storage buffer access, and maintenance4
  // (glslang's SPIR-V 1.6 compute shaders declare LocalSizeId).
  bool shaderFeatures = false;
  // A program written the way common frameworks write one: the device
  // enables VK_KHR_maintenance5 (its feature struct chained) and the
  // shader features above; every buffer is created
  // with VkBufferCreateInfo::usage = 0 and its usage in a chained
  // VkBufferUsageFlags2CreateInfoKHR, and ray tracing pipelines give their
  // flags in a chained VkPipelineCreateFlags2CreateInfoKHR.
  bool framework = false;
};

// The packaged Khronos validation layer (1.3.239) predates
// VK_KHR_maintenance5 and reports each of its structures in a chain as
// "... pNext chain includes a structure with unknown VkStructureType
// (1000470000)" (VUID-*-pNext-pNext), and the extension itself, once per
// device, as "Device Extension VK_KHR_maintenance5 is not supported by this
// layer" (VUID_Undefined). Only for a framework-style device, and only those
// messages (for the three maintenance5 structures the harness chains) are
// dropped: every other message still fails the test.
inline bool isUnknownMaintenance5Structure(const VkDebugUtilsMessengerCallbackDataEXT& data) {
  const std::string id = data.pMessageIdName ? data.pMessageIdName : "";
  const std::string message = data.pMessage ? data.pMessage : "";
  if (id == "VUID_Undefined" &&
      message.find("Device Extension VK_KHR_maintenance5 is not supported by this layer.") !=
          std::string::npos)
    return true;
  const std::string suffix = "-pNext-pNext";
  if (id.rfind("VUID-", 0) != 0 || id.size() < suffix.size() ||
      id.compare(id.size() - suffix.size(), suffix.size(), suffix) != 0)
    return false;
  for (VkStructureType t : {ommx::vk5::kStructureTypePhysicalDeviceMaintenance5Features,
                            ommx::vk5::kStructureTypePipelineCreateFlags2CreateInfo,
                            ommx::vk5::kStructureTypeBufferUsageFlags2CreateInfo})
    if (message.find("includes a structure with unknown VkStructureType (" +
                     std::to_string(int(t)) + ")") != std::string::npos)
      return true;
  return false;
}

// `user`: the GpuOptions of the device the messenger belongs to.
inline VKAPI_ATTR VkBool32 VKAPI_CALL onMessage(VkDebugUtilsMessageSeverityFlagBitsEXT,
                                                VkDebugUtilsMessageTypeFlagsEXT,
                                                const VkDebugUtilsMessengerCallbackDataEXT* data,
                                                void* user) {
  const auto* options = static_cast<const GpuOptions*>(user);
  if (options && options->framework && isUnknownMaintenance5Structure(*data)) return VK_FALSE;
  std::lock_guard lock(gMessagesMutex);
  gMessages.push_back(data->pMessage ? data->pMessage : "(no message)");
  return VK_FALSE;
}

struct Buffer {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize size = 0;
  uint8_t* mapped = nullptr;
  VkDeviceAddress address = 0;
};

// One instance and device per test, with the layers enabled the way an
// application would (ppEnabledLayerNames; the layer path from the build).
class Gpu {
 public:
  // `micromap`: enable VK_EXT_opacity_micromap and its feature.
  explicit Gpu(bool micromap = true) : Gpu(GpuOptions{micromap}) {}
  explicit Gpu(const GpuOptions& options) : options_(options) {
    const bool micromap = options.micromap;
    const bool shaderFeatures = options.shaderFeatures || options.framework;
    // The build tree's layer, unless the environment names another folder
    // (an installed manifest: VK_ADD_LAYER_PATH=PREFIX/share/vulkan/explicit_layer.d).
    setenv("VK_ADD_LAYER_PATH", OMMX_LAYER_DIR, 0);
    VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
    app.apiVersion = VK_API_VERSION_1_3;
    const char* layers[] = {kOmmLayer, kValidation};  // first is closest to the application
    const char* extensions[] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME,
                                VK_EXT_VALIDATION_FEATURES_EXTENSION_NAME};
    const rawvk::ValidationChain chain(onMessage, &options_);
    VkInstanceCreateInfo ii{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO, &chain.messenger};
    ii.pApplicationInfo = &app;
    ii.enabledLayerCount = 2;
    ii.ppEnabledLayerNames = layers;
    ii.enabledExtensionCount = 2;
    ii.ppEnabledExtensionNames = extensions;
    if (vkCreateInstance(&ii, nullptr, &instance) != VK_SUCCESS) {
      error = "vkCreateInstance with the ommx and validation layers failed";
      return;
    }
    rawvk::createMessenger(instance, chain.messenger, &debugMessenger);
    uint32_t n = 1;
    vkEnumeratePhysicalDevices(instance, &n, &physical);
    if (n == 0) {
      error = "no physical device (is lavapipe installed?)";
      return;
    }
    VkPhysicalDeviceProperties props;
    vkGetPhysicalDeviceProperties(physical, &props);
    if (std::string(props.deviceName).find("llvmpipe") == std::string::npos) {
      error = std::string("expected lavapipe, got ") + props.deviceName;
      return;
    }

    VkPhysicalDeviceOpacityMicromapFeaturesEXT omm{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT};
    omm.micromap = VK_TRUE;
    // Ray queries and ray tracing pipelines: traversal through the layer.
    VkPhysicalDeviceRayTracingPipelineFeaturesKHR rt{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_FEATURES_KHR,
        micromap ? &omm : nullptr};
    rt.rayTracingPipeline = VK_TRUE;
    VkPhysicalDeviceRayQueryFeaturesKHR rq{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_QUERY_FEATURES_KHR,
                                           &rt};
    rq.rayQuery = VK_TRUE;
    VkPhysicalDeviceAccelerationStructureFeaturesKHR as{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR, &rq};
    as.accelerationStructure = VK_TRUE;
    // Graphics pipeline libraries let a stage carry its module inline (a
    // VkShaderModuleCreateInfo in the stage's pNext, module VK_NULL_HANDLE),
    // which the layer must lower as it lowers vkCreateShaderModule.
    VkPhysicalDeviceGraphicsPipelineLibraryFeaturesEXT gpl{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_GRAPHICS_PIPELINE_LIBRARY_FEATURES_EXT, &as};
    gpl.graphicsPipelineLibrary = VK_TRUE;
    VkPhysicalDeviceVulkan13Features f13{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES,
                                         &gpl};
    f13.synchronization2 = VK_TRUE;
    f13.dynamicRendering = VK_TRUE;
    f13.privateData = VK_TRUE;
    f13.maintenance4 = shaderFeatures;
    ommx::vk5::PhysicalDeviceMaintenance5Features m5{
        ommx::vk5::kStructureTypePhysicalDeviceMaintenance5Features, f13.pNext, VK_TRUE};
    if (options.framework) f13.pNext = &m5;
    VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
                                         &f13};
    f12.bufferDeviceAddress = VK_TRUE;
    f12.hostQueryReset = VK_TRUE;
    f12.descriptorIndexing = VK_TRUE;
    f12.scalarBlockLayout = shaderFeatures;
    f12.shaderInt8 = shaderFeatures;
    f12.storageBuffer8BitAccess = shaderFeatures;
    VkPhysicalDeviceVulkan11Features f11{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_1_FEATURES,
                                         &f12};
    f11.storageBuffer16BitAccess = shaderFeatures;
    VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &f11};
    f2.features.vertexPipelineStoresAndAtomics = VK_TRUE;  // ray queries in a vertex shader
    f2.features.shaderInt16 = shaderFeatures;
    f2.features.shaderInt64 = shaderFeatures;
    std::vector<const char*> deviceExtensions = {VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME,
                                                 VK_KHR_DEFERRED_HOST_OPERATIONS_EXTENSION_NAME,
                                                 VK_KHR_RAY_QUERY_EXTENSION_NAME,
                                                 VK_KHR_RAY_TRACING_PIPELINE_EXTENSION_NAME,
                                                 VK_KHR_PIPELINE_LIBRARY_EXTENSION_NAME,
                                                 VK_EXT_GRAPHICS_PIPELINE_LIBRARY_EXTENSION_NAME};
    if (micromap) deviceExtensions.push_back(VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME);
    if (options.framework)
      deviceExtensions.push_back("VK_KHR_maintenance5");  // newer than the headers
    if (rawvk::createDevice(physical, 0, &f2, deviceExtensions, &device) != VK_SUCCESS) {
      error = "vkCreateDevice failed";
      return;
    }
    vkGetDeviceQueue(device, 0, 0, &queue);
    VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
    vkCreateCommandPool(device, &pi, nullptr, &pool);
    if (micromap) {
#define LOAD(name) name = reinterpret_cast<PFN_vk##name>(vkGetDeviceProcAddr(device, "vk" #name))
      LOAD(CreateMicromapEXT);
      LOAD(DestroyMicromapEXT);
      LOAD(GetMicromapBuildSizesEXT);
      LOAD(CmdBuildMicromapsEXT);
      LOAD(CmdCopyMicromapEXT);
      LOAD(CmdCopyMicromapToMemoryEXT);
      LOAD(CmdCopyMemoryToMicromapEXT);
      LOAD(CmdWriteMicromapsPropertiesEXT);
      LOAD(GetDeviceMicromapCompatibilityEXT);
      LOAD(BuildMicromapsEXT);
    }
    LOAD(CreateAccelerationStructureKHR);
    LOAD(DestroyAccelerationStructureKHR);
    LOAD(GetAccelerationStructureBuildSizesKHR);
    LOAD(GetAccelerationStructureDeviceAddressKHR);
    LOAD(CmdBuildAccelerationStructuresKHR);
    LOAD(CmdCopyAccelerationStructureKHR);
    LOAD(CmdWriteAccelerationStructuresPropertiesKHR);
    LOAD(CreateRayTracingPipelinesKHR);
    LOAD(GetRayTracingShaderGroupHandlesKHR);
    LOAD(CmdTraceRaysKHR);
#undef LOAD
  }

  Gpu(const Gpu&) = delete;
  Gpu& operator=(const Gpu&) = delete;

  ~Gpu() {
    for (auto& b : buffers_) {
      vkDestroyBuffer(device, b.buffer, nullptr);
      vkFreeMemory(device, b.memory, nullptr);
    }
    if (pool) vkDestroyCommandPool(device, pool, nullptr);
    if (device) vkDestroyDevice(device, nullptr);
    rawvk::destroyMessenger(instance, debugMessenger);
    if (instance) vkDestroyInstance(instance, nullptr);
  }

  // A host-visible buffer with a device address, owned by the Gpu.
  Buffer buffer(VkDeviceSize size, VkBufferUsageFlags usage) {
    Buffer b;
    b.size = size;
    VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bi.size = size;
    bi.usage = usage | VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT;
    // Framework style: the usage only in the maintenance5 structure.
    const ommx::vk5::BufferUsageFlags2CreateInfo usage2{
        ommx::vk5::kStructureTypeBufferUsageFlags2CreateInfo, nullptr, bi.usage};
    if (options_.framework) {
      bi.pNext = &usage2;
      bi.usage = 0;
    }
    vkCreateBuffer(device, &bi, nullptr, &b.buffer);
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(device, b.buffer, &req);
    VkPhysicalDeviceMemoryProperties mp;
    vkGetPhysicalDeviceMemoryProperties(physical, &mp);
    const uint32_t type = rawvk::findMemoryType(
        mp, req.memoryTypeBits,
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO, nullptr,
                                    VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT};
    VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, &flags, req.size, type};
    vkAllocateMemory(device, &ai, nullptr, &b.memory);
    vkBindBufferMemory(device, b.buffer, b.memory, 0);
    void* p = nullptr;
    vkMapMemory(device, b.memory, 0, VK_WHOLE_SIZE, 0, &p);
    b.mapped = static_cast<uint8_t*>(p);
    VkBufferDeviceAddressInfo dai{VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO, nullptr, b.buffer};
    b.address = vkGetBufferDeviceAddress(device, &dai);
    buffers_.push_back(b);
    return b;
  }

  VkCommandBuffer begin() {
    VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    ai.commandPool = pool;
    ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    ai.commandBufferCount = 1;
    VkCommandBuffer cb;
    vkAllocateCommandBuffers(device, &ai, &cb);
    VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    vkBeginCommandBuffer(cb, &bi);
    return cb;
  }

  // Ends (unless `reuse`), submits, waits, and frees (unless `reuse`).
  void submit(VkCommandBuffer cb, bool reuse = false) {
    if (!reuse) vkEndCommandBuffer(cb);
    VkCommandBufferSubmitInfo ci{VK_STRUCTURE_TYPE_COMMAND_BUFFER_SUBMIT_INFO};
    ci.commandBuffer = cb;
    VkSubmitInfo2 si{VK_STRUCTURE_TYPE_SUBMIT_INFO_2};
    si.commandBufferInfoCount = 1;
    si.pCommandBufferInfos = &ci;
    vkQueueSubmit2(queue, 1, &si, VK_NULL_HANDLE);
    vkQueueWaitIdle(queue);
    if (!reuse) vkFreeCommandBuffers(device, pool, 1, &cb);
  }

  // A micromap in its own MICROMAP_STORAGE buffer, followed by `guard`
  // canary bytes that nothing may write.
  struct Mm {
    VkMicromapEXT handle = VK_NULL_HANDLE;
    Buffer storage;
    VkDeviceSize size = 0;
  };
  Mm micromap(VkDeviceSize size, VkDeviceSize guard = 256) {
    Mm m;
    m.size = size;
    m.storage = buffer(size + guard,
                       VK_BUFFER_USAGE_MICROMAP_STORAGE_BIT_EXT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT);
    std::memset(m.storage.mapped, 0xA5, size + guard);
    VkMicromapCreateInfoEXT ci{VK_STRUCTURE_TYPE_MICROMAP_CREATE_INFO_EXT};
    ci.buffer = m.storage.buffer;
    ci.size = size;
    ci.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
    CreateMicromapEXT(device, &ci, nullptr, &m.handle);
    micromaps_.push_back(m.handle);
    return m;
  }
  void destroyMicromaps() {
    for (VkMicromapEXT m : micromaps_) DestroyMicromapEXT(device, m, nullptr);
    micromaps_.clear();
  }

  const GpuOptions& options() const { return options_; }

  std::string error;
  VkInstance instance = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT debugMessenger = VK_NULL_HANDLE;
  VkPhysicalDevice physical = VK_NULL_HANDLE;
  VkDevice device = VK_NULL_HANDLE;
  VkQueue queue = VK_NULL_HANDLE;
  VkCommandPool pool = VK_NULL_HANDLE;
  PFN_vkCreateMicromapEXT CreateMicromapEXT = nullptr;
  PFN_vkDestroyMicromapEXT DestroyMicromapEXT = nullptr;
  PFN_vkGetMicromapBuildSizesEXT GetMicromapBuildSizesEXT = nullptr;
  PFN_vkCmdBuildMicromapsEXT CmdBuildMicromapsEXT = nullptr;
  PFN_vkCmdCopyMicromapEXT CmdCopyMicromapEXT = nullptr;
  PFN_vkCmdCopyMicromapToMemoryEXT CmdCopyMicromapToMemoryEXT = nullptr;
  PFN_vkCmdCopyMemoryToMicromapEXT CmdCopyMemoryToMicromapEXT = nullptr;
  PFN_vkCmdWriteMicromapsPropertiesEXT CmdWriteMicromapsPropertiesEXT = nullptr;
  PFN_vkGetDeviceMicromapCompatibilityEXT GetDeviceMicromapCompatibilityEXT = nullptr;
  PFN_vkBuildMicromapsEXT BuildMicromapsEXT = nullptr;
  PFN_vkCreateAccelerationStructureKHR CreateAccelerationStructureKHR = nullptr;
  PFN_vkDestroyAccelerationStructureKHR DestroyAccelerationStructureKHR = nullptr;
  PFN_vkGetAccelerationStructureBuildSizesKHR GetAccelerationStructureBuildSizesKHR = nullptr;
  PFN_vkGetAccelerationStructureDeviceAddressKHR GetAccelerationStructureDeviceAddressKHR = nullptr;
  PFN_vkCmdBuildAccelerationStructuresKHR CmdBuildAccelerationStructuresKHR = nullptr;
  PFN_vkCmdCopyAccelerationStructureKHR CmdCopyAccelerationStructureKHR = nullptr;
  PFN_vkCmdWriteAccelerationStructuresPropertiesKHR CmdWriteAccelerationStructuresPropertiesKHR =
      nullptr;
  PFN_vkCreateRayTracingPipelinesKHR CreateRayTracingPipelinesKHR = nullptr;
  PFN_vkGetRayTracingShaderGroupHandlesKHR GetRayTracingShaderGroupHandlesKHR = nullptr;
  PFN_vkCmdTraceRaysKHR CmdTraceRaysKHR = nullptr;

 private:
  GpuOptions options_;  // the messengers' user data: constructed first, never moved
  std::vector<Buffer> buffers_;
  std::vector<VkMicromapEXT> micromaps_;
};

// Every test runs on a fresh Gpu and fails on any validation message.
class LayerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    {
      std::lock_guard lock(gMessagesMutex);
      gMessages.clear();
    }
    gpu_ = std::make_unique<Gpu>(gpuOptions());
    ASSERT_TRUE(gpu_->error.empty()) << gpu_->error;
    ASSERT_NE(gpu_->CmdBuildMicromapsEXT, nullptr) << "the layer did not provide the extension";
  }
  // The device a test suite's tests run on.
  virtual GpuOptions gpuOptions() const { return {}; }
  void TearDown() override {
    if (gpu_) gpu_->destroyMicromaps();
    gpu_.reset();
    std::lock_guard lock(gMessagesMutex);
    for (const auto& m : gMessages) ADD_FAILURE() << "validation message: " << m;
  }
  Gpu& gpu() { return *gpu_; }
  std::unique_ptr<Gpu> gpu_;
};

// ------------------------------------------------------------ test inputs

// A micromap's build inputs as an application holds them.
struct Inputs {
  std::vector<VkMicromapUsageEXT> usage;
  std::vector<uint8_t> triangles;  // records, `stride` apart
  uint32_t stride = 8;
  std::vector<uint8_t> data;
  uint32_t count = 0;
};

// `levels` (level, format) per triangle; records `stride` apart; data
// regions in a shuffled order with random gaps, filled with random bytes.
inline Inputs makeInputs(std::mt19937& rng, const std::vector<std::pair<uint32_t, uint32_t>>& tris,
                         uint32_t stride = 8) {
  Inputs in;
  in.stride = stride;
  in.count = uint32_t(tris.size());
  std::vector<uint32_t> order(tris.size());
  std::iota(order.begin(), order.end(), 0u);
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<uint32_t> offsets(tris.size());
  uint64_t at = 0;
  for (uint32_t i : order) {
    at += rng() % 5;
    offsets[i] = uint32_t(at);
    at += ommx::triangleDataSize(tris[i].first, tris[i].second);
  }
  in.data.resize(at + rng() % 7);
  for (auto& b : in.data) b = uint8_t(rng());
  in.triangles.assign(size_t(stride) * tris.size(), 0xEE);
  for (size_t i = 0; i < tris.size(); ++i) {
    VkMicromapTriangleEXT t{offsets[i], uint16_t(tris[i].first), uint16_t(tris[i].second)};
    std::memcpy(in.triangles.data() + i * stride, &t, sizeof t);
    bool found = false;
    for (auto& u : in.usage)
      if (u.subdivisionLevel == tris[i].first && u.format == tris[i].second) {
        ++u.count;
        found = true;
      }
    if (!found) in.usage.push_back({1, tris[i].first, tris[i].second});
  }
  return in;
}

inline ommx::Micromap hostBuild(const Inputs& in) {
  std::vector<ommx::MicromapUsageKHR> usage;
  for (const auto& u : in.usage) usage.push_back({u.count, u.subdivisionLevel, u.format});
  ommx::MicromapBuildInput bi{usage, in.triangles.data(), in.stride, in.data};
  auto m = ommx::Micromap::build(bi);
  EXPECT_TRUE(m.ok()) << m.message();
  return std::move(m.value());
}

inline VkMicromapBuildInfoEXT buildInfo(const Inputs& in) {
  VkMicromapBuildInfoEXT bi{VK_STRUCTURE_TYPE_MICROMAP_BUILD_INFO_EXT};
  bi.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
  bi.mode = VK_BUILD_MICROMAP_MODE_BUILD_EXT;
  bi.flags = VK_BUILD_MICROMAP_ALLOW_COMPACTION_BIT_EXT;
  bi.usageCountsCount = uint32_t(in.usage.size());
  bi.pUsageCounts = in.usage.data();
  bi.triangleArrayStride = in.stride;
  return bi;
}

inline void barrier2(VkCommandBuffer cb, VkPipelineStageFlags2 srcStage, VkAccessFlags2 srcAccess,
                     VkPipelineStageFlags2 dstStage, VkAccessFlags2 dstAccess) {
  VkMemoryBarrier2 mb{
      VK_STRUCTURE_TYPE_MEMORY_BARRIER_2, nullptr, srcStage, srcAccess, dstStage, dstAccess};
  VkDependencyInfo dep{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
  dep.memoryBarrierCount = 1;
  dep.pMemoryBarriers = &mb;
  vkCmdPipelineBarrier2(cb, &dep);
}

// Builds `in` on the GPU with inputs that a transfer earlier in the same
// command buffer writes into place (a staging copy, as applications do).
inline Gpu::Mm gpuBuild(Gpu& gpu, const Inputs& in, VkDeviceSize extraStorage = 0) {
  VkMicromapBuildInfoEXT bi = buildInfo(in);
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  gpu.GetMicromapBuildSizesEXT(gpu.device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi,
                               &sizes);
  Gpu::Mm m = gpu.micromap(sizes.micromapSize + extraStorage);
  const VkDeviceSize triBytes = std::max<size_t>(in.triangles.size(), 4);
  const VkDeviceSize dataBytes = std::max<size_t>(in.data.size(), 4);
  Buffer staging = gpu.buffer(triBytes + dataBytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT);
  std::memcpy(staging.mapped, in.triangles.data(), in.triangles.size());
  std::memcpy(staging.mapped + triBytes, in.data.data(), in.data.size());
  const VkBufferUsageFlags inputUsage =
      VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  Buffer tri = gpu.buffer(triBytes, inputUsage);
  Buffer data = gpu.buffer(dataBytes, inputUsage);
  Buffer scratch = gpu.buffer(std::max<VkDeviceSize>(sizes.buildScratchSize, 4),
                              VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  VkCommandBuffer cb = gpu.begin();
  VkBufferCopy c1{0, 0, triBytes}, c2{triBytes, 0, dataBytes};
  vkCmdCopyBuffer(cb, staging.buffer, tri.buffer, 1, &c1);
  vkCmdCopyBuffer(cb, staging.buffer, data.buffer, 1, &c2);
  barrier2(cb, VK_PIPELINE_STAGE_2_TRANSFER_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
           VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_READ_BIT_EXT);
  bi.dstMicromap = m.handle;
  bi.triangleArray.deviceAddress = tri.address;
  bi.data.deviceAddress = data.address;
  bi.scratchData.deviceAddress = scratch.address;
  gpu.CmdBuildMicromapsEXT(cb, 1, &bi);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu.submit(cb);
  return m;
}

// A build's inputs in host-visible buffers, as an application writes them
// without a staging copy: `in`'s triangle records, its data (left unwritten
// with !copyData, for the caller to write before each submission) and
// `scratchBytes` of scratch; `bi` builds into `m` from them.
struct HostBuildInputs {
  Buffer triangles, data, scratch;
};
inline HostBuildInputs hostBuildInputs(Gpu& gpu, const Inputs& in, const Gpu::Mm& m,
                                       VkDeviceSize scratchBytes, VkMicromapBuildInfoEXT& bi,
                                       bool copyData = true) {
  const VkBufferUsageFlags usage = VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT;
  HostBuildInputs b{gpu.buffer(in.triangles.size(), usage), gpu.buffer(in.data.size(), usage),
                    gpu.buffer(scratchBytes, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT)};
  std::memcpy(b.triangles.mapped, in.triangles.data(), in.triangles.size());
  if (copyData) std::memcpy(b.data.mapped, in.data.data(), in.data.size());
  bi.dstMicromap = m.handle;
  bi.triangleArray.deviceAddress = b.triangles.address;
  bi.data.deviceAddress = b.data.address;
  bi.scratchData.deviceAddress = b.scratch.address;
  return b;
}

inline std::vector<uint8_t> storageBytes(const Gpu::Mm& m, VkDeviceSize n) {
  return std::vector<uint8_t>(m.storage.mapped, m.storage.mapped + n);
}

// The guard bytes after the micromap's range are untouched.
inline void expectGuardIntact(const Gpu::Mm& m) {
  for (VkDeviceSize i = m.size; i < m.storage.size; ++i)
    ASSERT_EQ(m.storage.mapped[i], 0xA5) << "byte " << i - m.size << " past the micromap written";
}

inline void expectImage(const Gpu::Mm& m, const ommx::Micromap& host) {
  const std::vector<uint8_t> want = host.deviceImage();
  ASSERT_LE(want.size(), m.size);
  const std::vector<uint8_t> got = storageBytes(m, want.size());
  for (size_t i = 0; i < want.size(); ++i)
    ASSERT_EQ(int(got[i]), int(want[i])) << "image byte " << i << " of " << want.size();
  expectGuardIntact(m);
}

inline uint32_t word(const Gpu::Mm& m, uint32_t index) {
  uint32_t v;
  std::memcpy(&v, m.storage.mapped + 4 * index, 4);
  return v;
}

struct Serialized {
  Buffer buffer;
  uint64_t size;
};

// One micromap query (compacted or serialization size), written and read back.
inline uint64_t queryMicromap(Gpu& gpu, const Gpu::Mm& m, VkQueryType type) {
  VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  qi.queryType = type;
  qi.queryCount = 1;
  VkQueryPool pool;
  vkCreateQueryPool(gpu.device, &qi, nullptr, &pool);
  VkCommandBuffer cb = gpu.begin();
  vkCmdResetQueryPool(cb, pool, 0, 1);
  gpu.CmdWriteMicromapsPropertiesEXT(cb, 1, &m.handle, qi.queryType, pool, 0);
  gpu.submit(cb);
  uint64_t value = 0;
  vkGetQueryPoolResults(gpu.device, pool, 0, 1, 8, &value, 8,
                        VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT);
  vkDestroyQueryPool(gpu.device, pool, nullptr);
  return value;
}

// A copy (CLONE or COMPACT) of `src` into `dst`.
inline void copyMicromap(Gpu& gpu, const Gpu::Mm& src, const Gpu::Mm& dst,
                         VkCopyMicromapModeEXT mode) {
  VkCommandBuffer cb = gpu.begin();
  VkCopyMicromapInfoEXT ci{VK_STRUCTURE_TYPE_COPY_MICROMAP_INFO_EXT};
  ci.src = src.handle;
  ci.dst = dst.handle;
  ci.mode = mode;
  gpu.CmdCopyMicromapEXT(cb, &ci);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu.submit(cb);
}

inline Serialized serialize(Gpu& gpu, const Gpu::Mm& m) {
  const uint64_t size = queryMicromap(gpu, m, VK_QUERY_TYPE_MICROMAP_SERIALIZATION_SIZE_EXT);
  // Exactly the serialized size plus a guard: the copy must stop at the end.
  Serialized s{gpu.buffer(size + 64, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT), size};
  std::memset(s.buffer.mapped, 0x5A, size + 64);
  VkCommandBuffer cb = gpu.begin();
  VkCopyMicromapToMemoryInfoEXT ci{VK_STRUCTURE_TYPE_COPY_MICROMAP_TO_MEMORY_INFO_EXT};
  ci.src = m.handle;
  ci.dst.deviceAddress = s.buffer.address;
  ci.mode = VK_COPY_MICROMAP_MODE_SERIALIZE_EXT;
  gpu.CmdCopyMicromapToMemoryEXT(cb, &ci);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu.submit(cb);
  return s;
}

inline void deserialize(Gpu& gpu, VkDeviceAddress src, const Gpu::Mm& dst) {
  VkCommandBuffer cb = gpu.begin();
  VkCopyMemoryToMicromapInfoEXT ci{VK_STRUCTURE_TYPE_COPY_MEMORY_TO_MICROMAP_INFO_EXT};
  ci.src.deviceAddress = src;
  ci.dst = dst.handle;
  ci.mode = VK_COPY_MICROMAP_MODE_DESERIALIZE_EXT;
  gpu.CmdCopyMemoryToMicromapEXT(cb, &ci);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu.submit(cb);
}

}  // namespace ommx_layer_test
