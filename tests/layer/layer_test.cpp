// VK_LAYER_OMMX_opacity_micromap, tested the way an application uses it:
// the raw Vulkan API with the layer loaded from the build tree and the
// Khronos validation layer (synchronization validation on) below it. Any
// validation message fails the test. ommx core appears only as the oracle of
// the expected micromap images, sizes and serialized bytes.
#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <numeric>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "kAppPushSpv.h"
#include "ommx/core/micromap.h"  // oracle only

#include "harness.h"
#include "messages.h"

namespace {
using namespace ommx_layer_test;

// ---------------------------------------------------------------- tests

TEST_F(LayerTest, ReportsExtensionFeaturesAndProperties) {
  uint32_t n = 0;
  vkEnumerateDeviceExtensionProperties(gpu().physical, nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  vkEnumerateDeviceExtensionProperties(gpu().physical, nullptr, &n, ext.data());
  EXPECT_EQ(std::count_if(ext.begin(), ext.end(),
                          [](const auto& e) {
                            return std::strcmp(e.extensionName,
                                               VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME) == 0;
                          }),
            1);
  VkPhysicalDeviceOpacityMicromapFeaturesEXT f{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT};
  f.micromapCaptureReplay = f.micromapHostCommands = VK_TRUE;
  VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &f};
  vkGetPhysicalDeviceFeatures2(gpu().physical, &f2);
  EXPECT_EQ(f.micromap, VK_TRUE);
  EXPECT_EQ(f.micromapCaptureReplay, VK_FALSE);
  EXPECT_EQ(f.micromapHostCommands, VK_FALSE);
  EXPECT_EQ(f2.pNext, &f) << "the chain is given back as the application built it";

  VkPhysicalDeviceOpacityMicromapPropertiesEXT p{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_PROPERTIES_EXT};
  VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &p};
  vkGetPhysicalDeviceProperties2(gpu().physical, &p2);
  EXPECT_EQ(p.maxOpacity2StateSubdivisionLevel, 12u);
  EXPECT_EQ(p.maxOpacity4StateSubdivisionLevel, 12u);

  // Host commands are not offered: the entry point fails instead of crashing.
  EXPECT_NE(gpu().BuildMicromapsEXT(gpu().device, VK_NULL_HANDLE, 0, nullptr), VK_SUCCESS);
  expectMessage("vkBuildMicromapsEXT: micromapHostCommands is not supported");
}

// VK_EXT_layer_settings as registry/vk.xml defines it (the 1.3.239 headers
// lack it): what an application chains to VkInstanceCreateInfo.
constexpr VkStructureType kLayerSettingsCreateInfo = VkStructureType(1000496000);
enum LayerSettingType : int32_t { kSettingBool32 = 0, kSettingUint32 = 3, kSettingString = 7 };
struct LayerSetting {
  const char* pLayerName;
  const char* pSettingName;
  LayerSettingType type;
  uint32_t valueCount;
  const void* pValues;
};
struct LayerSettingsCreateInfo {
  VkStructureType sType;
  const void* pNext;
  uint32_t settingCount;
  const LayerSetting* pSettings;
};

// The subdivision level reported on an instance of its own (settings are
// read when an instance is created) with `settings` chained, if any. Its
// messenger is chained too, so messages during vkCreateInstance are heard.
uint32_t reportedLevel(const std::vector<LayerSetting>& settings = {}) {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_3;
  const char* layers[] = {kOmmLayer, kValidation};
  const char* extensions[] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
  LayerSettingsCreateInfo s{kLayerSettingsCreateInfo, nullptr, uint32_t(settings.size()),
                            settings.data()};
  VkDebugUtilsMessengerCreateInfoEXT messenger{
      VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT, settings.empty() ? nullptr : &s};
  messenger.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                              VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
  messenger.messageType =
      VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT;
  messenger.pfnUserCallback = onMessage;
  VkInstanceCreateInfo ii{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO, &messenger};
  ii.pApplicationInfo = &app;
  ii.enabledLayerCount = 2;
  ii.ppEnabledLayerNames = layers;
  ii.enabledExtensionCount = 1;
  ii.ppEnabledExtensionNames = extensions;
  VkInstance instance = VK_NULL_HANDLE;
  if (vkCreateInstance(&ii, nullptr, &instance) != VK_SUCCESS) {
    ADD_FAILURE() << "vkCreateInstance failed";
    return 0;
  }
  uint32_t n = 1;
  VkPhysicalDevice physical = VK_NULL_HANDLE;
  vkEnumeratePhysicalDevices(instance, &n, &physical);
  VkPhysicalDeviceOpacityMicromapPropertiesEXT p{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_PROPERTIES_EXT};
  VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &p};
  vkGetPhysicalDeviceProperties2(physical, &p2);
  vkDestroyInstance(instance, nullptr);
  // The validation layer of the 1.3.239 SDK predates VK_EXT_layer_settings
  // and calls the structure unknown. The layer passes it down as given: it
  // may carry settings of layers below, which are not the layer's to take
  // away. Only that message is dropped (newer validation layers know the
  // structure and say nothing).
  {
    std::lock_guard lock(gMessagesMutex);
    gMessages.erase(std::remove_if(gMessages.begin(), gMessages.end(),
                                   [](const std::string& m) {
                                     return m.find("VUID-VkInstanceCreateInfo-pNext-pNext") !=
                                                std::string::npos &&
                                            m.find("unknown VkStructureType (1000496000)") !=
                                                std::string::npos;
                                   }),
                    gMessages.end());
  }
  EXPECT_EQ(p.maxOpacity2StateSubdivisionLevel, p.maxOpacity4StateSubdivisionLevel);
  return p.maxOpacity2StateSubdivisionLevel;
}

TEST_F(LayerTest, SettingsFromLayerSettingsCreateInfo) {
  const uint32_t level = 15;
  const char* text = "14";
  EXPECT_EQ(reportedLevel({{kOmmLayer, "max_subdivision_level", kSettingUint32, 1, &level}}), 15u);
  EXPECT_EQ(reportedLevel({{kOmmLayer, "max_subdivision_level", kSettingString, 1, &text}}), 14u);
  // Another layer's setting of the same name is not ours.
  EXPECT_EQ(reportedLevel({{kValidation, "max_subdivision_level", kSettingUint32, 1, &level}}),
            12u);
  EXPECT_EQ(reportedLevel(), 12u);
}

TEST_F(LayerTest, SettingsFromTheEnvironment) {
  const uint32_t level = 15;
  setenv("VK_OMMX_OPACITY_MICROMAP_MAX_SUBDIVISION_LEVEL", "13", 1);
  EXPECT_EQ(reportedLevel(), 13u);
  // The environment wins over the application's settings.
  EXPECT_EQ(reportedLevel({{kOmmLayer, "max_subdivision_level", kSettingUint32, 1, &level}}), 13u);
  unsetenv("VK_OMMX_OPACITY_MICROMAP_MAX_SUBDIVISION_LEVEL");
  setenv("OMMX_LAYER_MAX_SUBDIVISION_LEVEL", "14", 1);  // the older name
  EXPECT_EQ(reportedLevel(), 14u);
  unsetenv("OMMX_LAYER_MAX_SUBDIVISION_LEVEL");
}

TEST_F(LayerTest, SettingsWithBadValuesSaySoAndUseTheDefault) {
  const uint32_t low = 2;
  EXPECT_EQ(reportedLevel({{kOmmLayer, "max_subdivision_level", kSettingUint32, 1, &low}}), 12u);
  expectMessage(
      "VkLayerSettingEXT VK_LAYER_OMMX_opacity_micromap max_subdivision_level = 2 is "
      "not an integer in [3, 15]; using 12");
  const VkBool32 yes = VK_TRUE;
  const char* maybe = "maybe";
  reportedLevel({{kOmmLayer, "force_enable", kSettingBool32, 1, &yes},
                 {kOmmLayer, "driver_keeps_ray_flag_bits", kSettingString, 1, &maybe}});
  expectMessage("driver_keeps_ray_flag_bits = maybe is not 0, 1, true or false");
  setenv("VK_OMMX_OPACITY_MICROMAP_MAX_SUBDIVISION_LEVEL", "twelve", 1);
  EXPECT_EQ(reportedLevel(), 12u);
  unsetenv("VK_OMMX_OPACITY_MICROMAP_MAX_SUBDIVISION_LEVEL");
  expectMessage(
      "VK_OMMX_OPACITY_MICROMAP_MAX_SUBDIVISION_LEVEL=twelve is not an integer in [3, "
      "15]; using 12");
  setenv("OMMX_LAYER_MAX_TLAS", "1", 1);
  reportedLevel();
  unsetenv("OMMX_LAYER_MAX_TLAS");
  expectMessage("OMMX_LAYER_MAX_TLAS=1 is not an integer in [2, 16777215]; using 16384");
}

TEST_F(LayerTest, BuildSizesMatchTheHostImage) {
  std::vector<VkMicromapUsageEXT> usage = {{3, 0, 1}, {2, 4, 2}, {5, 12, 1}};
  VkMicromapBuildInfoEXT bi{VK_STRUCTURE_TYPE_MICROMAP_BUILD_INFO_EXT};
  bi.usageCountsCount = 3;
  bi.pUsageCounts = usage.data();
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  gpu().GetMicromapBuildSizesEXT(gpu().device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi,
                                 &sizes);
  // Header 48, 3 bins of 12 -> records at 88, 10 records -> data at 168;
  // data 3*1 + 2*64 + 5*2^21 bytes, padded to 8.
  const uint64_t data = 3 + 2 * 64 + 5 * (uint64_t(1) << 21);
  EXPECT_EQ(sizes.micromapSize, (168 + data + 7) / 8 * 8);
  EXPECT_GE(sizes.buildScratchSize, 10u * 12u);
  EXPECT_EQ(sizes.discardable, VK_FALSE);
}

// The micromap commands on a plain device and on one set up the way
// frameworks set theirs up (maintenance5: every buffer's usage in a chained
// VkBufferUsageFlags2CreateInfoKHR, VkBufferCreateInfo::usage 0), where the
// layer must find the usage, and so the extents, of every buffer it reads
// and writes at a device address.
class LayerCommands : public LayerTest, public ::testing::WithParamInterface<bool> {
 protected:
  GpuOptions gpuOptions() const override { return {.framework = GetParam()}; }
};
INSTANTIATE_TEST_SUITE_P(Devices, LayerCommands, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& i) {
                           return i.param ? "Framework" : "Plain";
                         });

TEST_P(LayerCommands, GpuBuildMatchesHostImageOnRandomInputs) {
  std::mt19937 rng(1234);
  for (int round = 0; round < 6; ++round) {
    std::vector<std::pair<uint32_t, uint32_t>> tris;
    const uint32_t n = 1 + rng() % (round < 3 ? 40 : 700);  // several 256-triangle blocks
    for (uint32_t i = 0; i < n; ++i) tris.push_back({rng() % 6, 1 + rng() % 2});
    Inputs in = makeInputs(rng, tris);
    Gpu::Mm m = gpuBuild(gpu(), in);
    expectImage(m, hostBuild(in));
    if (HasFatalFailure()) return;
  }
}

TEST_P(LayerCommands, StridesAreHonoured) {
  std::mt19937 rng(77);
  for (uint32_t stride : {8u, 12u, 20u, 64u}) {
    std::vector<std::pair<uint32_t, uint32_t>> tris;
    for (int i = 0; i < 50; ++i) tris.push_back({rng() % 4, 1 + rng() % 2});
    Inputs in = makeInputs(rng, tris, stride);
    Gpu::Mm m = gpuBuild(gpu(), in);
    SCOPED_TRACE("stride " + std::to_string(stride));
    expectImage(m, hostBuild(in));
  }
}

TEST_F(LayerTest, EveryFormatAndLevelUpToTheMaximum) {
  VkPhysicalDeviceOpacityMicromapPropertiesEXT p{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_PROPERTIES_EXT};
  VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &p};
  vkGetPhysicalDeviceProperties2(gpu().physical, &p2);
  std::mt19937 rng(5);
  std::vector<std::pair<uint32_t, uint32_t>> tris;
  uint64_t microTriangles = 0;
  for (uint32_t level = 0; level <= p.maxOpacity2StateSubdivisionLevel; ++level)
    for (uint32_t format : {1u, 2u}) {
      tris.push_back({level, format});
      microTriangles += uint64_t(1) << (2 * level);
    }
  Inputs in = makeInputs(rng, tris);
  gpuBuild(gpu(), in);  // the first build also compiles the layer's pipelines
  const auto t0 = std::chrono::steady_clock::now();
  Gpu::Mm m = gpuBuild(gpu(), in);
  const auto t1 = std::chrono::steady_clock::now();
  ommx::Micromap host = hostBuild(in);
  const auto t2 = std::chrono::steady_clock::now();
  expectImage(m, host);
  const double gpuS = std::chrono::duration<double>(t1 - t0).count();
  const double hostS = std::chrono::duration<double>(t2 - t1).count();
  // Throughput, for the record (the GPU time includes the staging copy of
  // the inputs and the submission; pipelines already exist).
  std::printf(
      "micromap build, %llu micro-triangles: GPU (layer, lavapipe) %.3f s = %.3g/s, "
      "host ommx::Micromap::build %.3f s = %.3g/s\n",
      (unsigned long long)microTriangles, gpuS, microTriangles / gpuS, hostS,
      microTriangles / hostS);
}

TEST_P(LayerCommands, CloneAndCompactCopyTheImage) {
  std::mt19937 rng(9);
  std::vector<std::pair<uint32_t, uint32_t>> tris;
  for (int i = 0; i < 300; ++i) tris.push_back({rng() % 5, 1 + rng() % 2});
  Inputs in = makeInputs(rng, tris);
  ommx::Micromap host = hostBuild(in);
  Gpu::Mm src = gpuBuild(gpu(), in, /*extraStorage=*/1024);  // compaction has room to save
  // The compacted size, from the query.
  VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  qi.queryType = VK_QUERY_TYPE_MICROMAP_COMPACTED_SIZE_EXT;
  qi.queryCount = 1;
  VkQueryPool pool;
  VK_CHECK(vkCreateQueryPool(gpu().device, &qi, nullptr, &pool));
  VkCommandBuffer cb = gpu().begin();
  vkCmdResetQueryPool(cb, pool, 0, 1);
  gpu().CmdWriteMicromapsPropertiesEXT(cb, 1, &src.handle, qi.queryType, pool, 0);
  gpu().submit(cb);
  uint64_t compacted = 0;
  VK_CHECK(vkGetQueryPoolResults(gpu().device, pool, 0, 1, 8, &compacted, 8,
                                 VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT));
  EXPECT_EQ(compacted, host.deviceImage().size());
  vkDestroyQueryPool(gpu().device, pool, nullptr);

  Gpu::Mm clone = gpu().micromap(src.size);
  Gpu::Mm compact = gpu().micromap(compacted);
  cb = gpu().begin();
  VkCopyMicromapInfoEXT ci{VK_STRUCTURE_TYPE_COPY_MICROMAP_INFO_EXT};
  ci.src = src.handle;
  ci.dst = clone.handle;
  ci.mode = VK_COPY_MICROMAP_MODE_CLONE_EXT;
  gpu().CmdCopyMicromapEXT(cb, &ci);
  ci.dst = compact.handle;
  ci.mode = VK_COPY_MICROMAP_MODE_COMPACT_EXT;
  gpu().CmdCopyMicromapEXT(cb, &ci);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu().submit(cb);
  expectImage(clone, host);
  expectImage(compact, host);
}

TEST_P(LayerCommands, SerializeDeserializeRoundTrip) {
  std::mt19937 rng(31);
  std::vector<std::pair<uint32_t, uint32_t>> tris;
  for (int i = 0; i < 97; ++i) tris.push_back({rng() % 6, 1 + rng() % 2});
  tris.push_back({0, 1});  // a 1-byte triangle last: the stream's length is not a multiple of 4
  Inputs in = makeInputs(rng, tris);
  ommx::Micromap host = hostBuild(in);
  Gpu::Mm m = gpuBuild(gpu(), in);
  Serialized s = serialize(gpu(), m);
  const std::vector<uint8_t> want = host.serialize();
  ASSERT_EQ(s.size, want.size());
  ASSERT_NE(want.size() % 4, 0u);
  for (size_t i = 0; i < want.size(); ++i)
    ASSERT_EQ(int(s.buffer.mapped[i]), int(want[i])) << "serialized byte " << i;
  for (size_t i = want.size(); i < want.size() + 64; ++i)
    ASSERT_EQ(s.buffer.mapped[i], 0x5A) << "written past the serialized size";

  VkMicromapVersionInfoEXT vi{VK_STRUCTURE_TYPE_MICROMAP_VERSION_INFO_EXT};
  vi.pVersionData = s.buffer.mapped;
  VkAccelerationStructureCompatibilityKHR compat;
  gpu().GetDeviceMicromapCompatibilityEXT(gpu().device, &vi, &compat);
  EXPECT_EQ(compat, VK_ACCELERATION_STRUCTURE_COMPATIBILITY_COMPATIBLE_KHR);

  Gpu::Mm back = gpu().micromap(host.deviceImage().size());
  deserialize(gpu(), s.buffer.address, back);
  expectImage(back, host);
}

TEST_F(LayerTest, IncompatibleSerializedDataIsRefused) {
  std::mt19937 rng(8);
  Inputs in = makeInputs(rng, {{3, 2}, {1, 1}});
  Gpu::Mm m = gpuBuild(gpu(), in);
  Serialized s = serialize(gpu(), m);
  s.buffer.mapped[5] ^= 0x40;  // a driver UUID byte
  VkMicromapVersionInfoEXT vi{VK_STRUCTURE_TYPE_MICROMAP_VERSION_INFO_EXT};
  vi.pVersionData = s.buffer.mapped;
  VkAccelerationStructureCompatibilityKHR compat;
  gpu().GetDeviceMicromapCompatibilityEXT(gpu().device, &vi, &compat);
  EXPECT_EQ(compat, VK_ACCELERATION_STRUCTURE_COMPATIBILITY_INCOMPATIBLE_KHR);
  // Loading it anyway (undefined) gives the documented empty INVALID micromap.
  Gpu::Mm back = gpu().micromap(4096);
  deserialize(gpu(), s.buffer.address, back);
  EXPECT_EQ(word(back, 0), 0x444D584Fu);  // magic
  EXPECT_EQ(word(back, 2), 1u);           // flags: INVALID
  EXPECT_EQ(word(back, 3), 0u);           // no triangles
  EXPECT_EQ(word(back, 8), 48u);          // the header alone
  for (uint32_t i = 48; i < 4096; ++i) ASSERT_EQ(back.storage.mapped[i], 0xA5) << i;
}

TEST_P(LayerCommands, QueryResultsGetCopyAndReset) {
  std::mt19937 rng(3);
  Inputs a = makeInputs(rng, {{2, 1}, {5, 2}, {0, 2}});
  Inputs b = makeInputs(rng, {{7, 2}});
  ommx::Micromap ha = hostBuild(a), hb = hostBuild(b);
  Gpu::Mm ma = gpuBuild(gpu(), a), mb = gpuBuild(gpu(), b);
  VkMicromapEXT both[] = {ma.handle, mb.handle};

  VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  qi.queryType = VK_QUERY_TYPE_MICROMAP_SERIALIZATION_SIZE_EXT;
  qi.queryCount = 4;
  VkQueryPool serial, compact;
  VK_CHECK(vkCreateQueryPool(gpu().device, &qi, nullptr, &serial));
  qi.queryType = VK_QUERY_TYPE_MICROMAP_COMPACTED_SIZE_EXT;
  VK_CHECK(vkCreateQueryPool(gpu().device, &qi, nullptr, &compact));
  Buffer out = gpu().buffer(256, VK_BUFFER_USAGE_TRANSFER_DST_BIT);
  std::memset(out.mapped, 0xCC, 256);

  VkCommandBuffer cb = gpu().begin();
  vkCmdResetQueryPool(cb, serial, 0, 4);
  vkCmdResetQueryPool(cb, compact, 0, 4);
  gpu().CmdWriteMicromapsPropertiesEXT(cb, 2, both, VK_QUERY_TYPE_MICROMAP_SERIALIZATION_SIZE_EXT,
                                       serial, 1);
  gpu().CmdWriteMicromapsPropertiesEXT(cb, 2, both, VK_QUERY_TYPE_MICROMAP_COMPACTED_SIZE_EXT,
                                       compact, 0);
  // 64-bit with availability: queries 0..3 of the serialization pool (0, 3 unwritten).
  vkCmdCopyQueryPoolResults(cb, serial, 0, 4, out.buffer, 0, 16,
                            VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WITH_AVAILABILITY_BIT);
  // 32-bit, waiting, stride 12: the compacted sizes.
  vkCmdCopyQueryPoolResults(cb, compact, 0, 2, out.buffer, 128, 12, VK_QUERY_RESULT_WAIT_BIT);
  barrier2(cb, VK_PIPELINE_STAGE_2_TRANSFER_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu().submit(cb);

  auto u64 = [&](size_t at) {
    uint64_t v;
    std::memcpy(&v, out.mapped + at, 8);
    return v;
  };
  auto u32 = [&](size_t at) {
    uint32_t v;
    std::memcpy(&v, out.mapped + at, 4);
    return v;
  };
  EXPECT_EQ(u64(0), 0xCCCCCCCCCCCCCCCCull) << "unavailable, no PARTIAL: value not written";
  EXPECT_EQ(u64(8), 0u);
  EXPECT_EQ(u64(16), ha.serializedSize());
  EXPECT_EQ(u64(24), 1u);
  EXPECT_EQ(u64(32), hb.serializedSize());
  EXPECT_EQ(u64(40), 1u);
  EXPECT_EQ(u64(56), 0u);
  EXPECT_EQ(u32(128), ha.deviceImage().size());
  EXPECT_EQ(u32(140), hb.deviceImage().size());
  EXPECT_EQ(u32(132), 0xCCCCCCCCu) << "between the strided results: untouched";

  // Host results: 32-bit with availability, not waiting.
  uint32_t host[8];
  std::fill(std::begin(host), std::end(host), 0xFFFFFFFFu);
  EXPECT_EQ(vkGetQueryPoolResults(gpu().device, serial, 0, 4, sizeof host, host, 8,
                                  VK_QUERY_RESULT_WITH_AVAILABILITY_BIT),
            VK_NOT_READY);
  EXPECT_EQ(host[1], 0u);
  EXPECT_EQ(host[2], ha.serializedSize());
  EXPECT_EQ(host[3], 1u);
  EXPECT_EQ(host[5], 1u);
  EXPECT_EQ(host[7], 0u);
  uint64_t sizes[2];
  VK_CHECK(vkGetQueryPoolResults(gpu().device, compact, 0, 2, sizeof sizes, sizes, 8,
                                 VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT));
  EXPECT_EQ(sizes[0], ha.deviceImage().size());
  EXPECT_EQ(sizes[1], hb.deviceImage().size());

  // Resets: on the device, then on the host.
  cb = gpu().begin();
  vkCmdResetQueryPool(cb, compact, 0, 1);
  gpu().submit(cb);
  uint64_t r[4];
  EXPECT_EQ(vkGetQueryPoolResults(gpu().device, compact, 0, 2, sizeof r, r, 16,
                                  VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WITH_AVAILABILITY_BIT),
            VK_NOT_READY);
  EXPECT_EQ(r[1], 0u);
  EXPECT_EQ(r[3], 1u);
  vkResetQueryPool(gpu().device, compact, 1, 1);
  EXPECT_EQ(vkGetQueryPoolResults(gpu().device, compact, 1, 1, 16, r, 16,
                                  VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WITH_AVAILABILITY_BIT),
            VK_NOT_READY);
  EXPECT_EQ(r[1], 0u);
  vkDestroyQueryPool(gpu().device, serial, nullptr);
  vkDestroyQueryPool(gpu().device, compact, nullptr);
}

TEST_P(LayerCommands, CommandBufferResubmittedWithNewInputs) {
  std::mt19937 rng(21);
  std::vector<std::pair<uint32_t, uint32_t>> tris;
  for (int i = 0; i < 40; ++i) tris.push_back({rng() % 4, 1 + rng() % 2});
  Inputs in = makeInputs(rng, tris);
  VkMicromapBuildInfoEXT bi = buildInfo(in);
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  gpu().GetMicromapBuildSizesEXT(gpu().device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi,
                                 &sizes);
  Gpu::Mm m = gpu().micromap(sizes.micromapSize);
  const HostBuildInputs inputs =
      hostBuildInputs(gpu(), in, m, sizes.buildScratchSize, bi, /*copyData=*/false);
  const Buffer& data = inputs.data;
  VkCommandBuffer cb = gpu().begin();
  barrier2(cb, VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_WRITE_BIT,
           VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_READ_BIT_EXT);
  gpu().CmdBuildMicromapsEXT(cb, 1, &bi);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  vkEndCommandBuffer(cb);
  for (int submission = 0; submission < 4; ++submission) {
    for (auto& b : in.data) b = uint8_t(rng());
    std::memcpy(data.mapped, in.data.data(), in.data.size());
    gpu().submit(cb, /*reuse=*/true);
    SCOPED_TRACE("submission " + std::to_string(submission));
    expectImage(m, hostBuild(in));
  }
  vkFreeCommandBuffers(gpu().device, gpu().pool, 1, &cb);
}

TEST_F(LayerTest, ApplicationComputeStateIsPreserved) {
  VkDevice dev = gpu().device;
  VkDescriptorSetLayoutBinding binding{0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1,
                                       VK_SHADER_STAGE_COMPUTE_BIT};
  VkDescriptorSetLayoutCreateInfo dli{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  dli.bindingCount = 1;
  dli.pBindings = &binding;
  VkDescriptorSetLayout setLayout;
  vkCreateDescriptorSetLayout(dev, &dli, nullptr, &setLayout);
  VkPushConstantRange range{VK_SHADER_STAGE_COMPUTE_BIT, 0, 8};
  VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pli.setLayoutCount = 1;
  pli.pSetLayouts = &setLayout;
  pli.pushConstantRangeCount = 1;
  pli.pPushConstantRanges = &range;
  VkPipelineLayout layout;
  vkCreatePipelineLayout(dev, &pli, nullptr, &layout);
  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = sizeof(kAppPushSpv);
  mi.pCode = kAppPushSpv;
  VkShaderModule module;
  vkCreateShaderModule(dev, &mi, nullptr, &module);
  VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO,
              nullptr,
              0,
              VK_SHADER_STAGE_COMPUTE_BIT,
              module,
              "main"};
  ci.layout = layout;
  VkPipeline pipeline;
  vkCreateComputePipelines(dev, VK_NULL_HANDLE, 1, &ci, nullptr, &pipeline);
  VkDescriptorPoolSize ps{VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1};
  VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  dpi.maxSets = 1;
  dpi.poolSizeCount = 1;
  dpi.pPoolSizes = &ps;
  VkDescriptorPool dpool;
  vkCreateDescriptorPool(dev, &dpi, nullptr, &dpool);
  VkDescriptorSetAllocateInfo dsai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO, nullptr, dpool,
                                   1, &setLayout};
  VkDescriptorSet set;
  vkAllocateDescriptorSets(dev, &dsai, &set);
  Buffer out = gpu().buffer(16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  VkDescriptorBufferInfo dbi{out.buffer, 0, 16};
  VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
  w.dstSet = set;
  w.descriptorCount = 1;
  w.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  w.pBufferInfo = &dbi;
  vkUpdateDescriptorSets(dev, 1, &w, 0, nullptr);

  std::mt19937 rng(4);
  Inputs in = makeInputs(rng, {{4, 2}, {2, 1}});
  VkMicromapBuildInfoEXT bi = buildInfo(in);
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  gpu().GetMicromapBuildSizesEXT(dev, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi, &sizes);
  Gpu::Mm m = gpu().micromap(sizes.micromapSize);
  [[maybe_unused]] const HostBuildInputs inputs =
      hostBuildInputs(gpu(), in, m, sizes.buildScratchSize, bi);

  VkCommandBuffer cb = gpu().begin();
  vkCmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline);
  vkCmdBindDescriptorSets(cb, VK_PIPELINE_BIND_POINT_COMPUTE, layout, 0, 1, &set, 0, nullptr);
  const uint32_t values[2] = {0xC0FFEEu, 0xBEEFu};
  vkCmdPushConstants(cb, layout, VK_SHADER_STAGE_COMPUTE_BIT, 0, 8, values);
  gpu().CmdBuildMicromapsEXT(cb, 1, &bi);  // layer dispatches in between
  vkCmdDispatch(cb, 1, 1, 1);              // relies on the state bound above
  barrier2(cb, VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT, VK_ACCESS_2_MEMORY_WRITE_BIT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu().submit(cb);
  uint32_t got[2];
  std::memcpy(got, out.mapped, 8);
  EXPECT_EQ(got[0], values[0]);
  EXPECT_EQ(got[1], values[1]);
  expectImage(m, hostBuild(in));

  vkDestroyDescriptorPool(dev, dpool, nullptr);
  vkDestroyPipeline(dev, pipeline, nullptr);
  vkDestroyShaderModule(dev, module, nullptr);
  vkDestroyPipelineLayout(dev, layout, nullptr);
  vkDestroyDescriptorSetLayout(dev, setLayout, nullptr);
}

// Undefined inputs (docs/layer.md): records that cannot be read or are
// wrong become NONE records, nothing is written outside the micromap and
// nothing is read outside the input buffers (the inputs lie at the very end
// of their buffers, so any overrun would leave them).
TEST_F(LayerTest, BadInputsStayInBounds) {
  // Four triangles per the histogram (level 2 4-state: 4 bytes each), but:
  // record 1 has format 7, record 2 has level 13 (> 12), record 3's data
  // lies past the data buffer; the triangle array holds only 4 records.
  std::vector<VkMicromapUsageEXT> usage = {{4, 2, 2}};
  const VkMicromapTriangleEXT records[4] = {{0, 2, 2}, {4, 2, 7}, {8, 13, 2}, {13, 2, 2}};
  std::vector<uint8_t> data(16);
  for (size_t i = 0; i < data.size(); ++i) data[i] = uint8_t(0x10 + i);

  VkMicromapBuildInfoEXT bi{VK_STRUCTURE_TYPE_MICROMAP_BUILD_INFO_EXT};
  bi.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
  bi.usageCountsCount = 1;
  bi.pUsageCounts = usage.data();
  bi.triangleArrayStride = 8;
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  gpu().GetMicromapBuildSizesEXT(gpu().device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi,
                                 &sizes);
  // 48 header + 12 usage -> records at 64, data at 96, 16 bytes -> 112.
  ASSERT_EQ(sizes.micromapSize, 112u);
  Gpu::Mm m = gpu().micromap(sizes.micromapSize);
  const VkBufferUsageFlags inputUsage = VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT;
  Buffer tri = gpu().buffer(sizeof records, inputUsage);
  Buffer dataBuf = gpu().buffer(data.size(), inputUsage);
  Buffer scratch = gpu().buffer(sizes.buildScratchSize, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  std::memcpy(tri.mapped, records, sizeof records);
  std::memcpy(dataBuf.mapped, data.data(), data.size());
  bi.dstMicromap = m.handle;
  bi.triangleArray.deviceAddress = tri.address;
  bi.data.deviceAddress = dataBuf.address;
  bi.scratchData.deviceAddress = scratch.address;

  VkCommandBuffer cb = gpu().begin();
  gpu().CmdBuildMicromapsEXT(cb, 1, &bi);
  // A second build of the same micromap claims 100 triangles of a 4-record array.
  Gpu::Mm big = [&] {
    std::vector<VkMicromapUsageEXT> u = {{100, 0, 1}};
    VkMicromapBuildInfoEXT b2 = bi;
    b2.pUsageCounts = u.data();
    VkMicromapBuildSizesInfoEXT s2{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
    gpu().GetMicromapBuildSizesEXT(gpu().device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR,
                                   &b2, &s2);
    Gpu::Mm mm = gpu().micromap(s2.micromapSize);
    Buffer s = gpu().buffer(s2.buildScratchSize, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    b2.dstMicromap = mm.handle;
    b2.scratchData.deviceAddress = s.address;
    gpu().CmdBuildMicromapsEXT(cb, 1, &b2);
    return mm;
  }();
  // A histogram past the limits: the whole build is refused.
  std::vector<VkMicromapUsageEXT> tooDeep = {{1, 13, 1}};
  VkMicromapBuildInfoEXT b3 = bi;
  b3.pUsageCounts = tooDeep.data();
  Gpu::Mm refused = gpu().micromap(4096);
  b3.dstMicromap = refused.handle;
  gpu().CmdBuildMicromapsEXT(cb, 1, &b3);
  expectMessage(
      "vkCmdBuildMicromapsEXT: usageCounts[0]: subdivisionLevel 13 exceeds "
      "maxOpacity2StateSubdivisionLevel 12; the micromap is built empty and INVALID");
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  gpu().submit(cb);

  // Only record 0 is valid; it is packed first, its bytes copied.
  EXPECT_EQ(word(m, 3), 4u);    // triangle count from the histogram
  EXPECT_EQ(word(m, 16), 96u);  // record 0 -> data start
  EXPECT_EQ(word(m, 17), 2u | 2u << 16);
  for (uint32_t r = 1; r < 4; ++r) {
    EXPECT_EQ(word(m, 16 + 2 * r), 0u) << "record " << r;
    EXPECT_EQ(word(m, 17 + 2 * r), 0u) << "record " << r;
  }
  EXPECT_EQ(word(m, 24), 0x13121110u);
  for (uint32_t w = 25; w < 28; ++w) EXPECT_EQ(word(m, w), 0u) << "data word " << w - 24;
  expectGuardIntact(m);

  // 100 claimed, 4 readable: of those only record 0 is valid (level 2
  // 4-state, 4 bytes, within the 100 the histogram plans); the other three
  // are bad as above and the 96 past the array are unreadable: NONE.
  const uint32_t records0 = word(big, 4);
  EXPECT_EQ(word(big, records0 / 4), word(big, 5));  // record 0 -> data start
  EXPECT_EQ(word(big, records0 / 4 + 1), 2u | 2u << 16);
  for (uint32_t r = 1; r < 4; ++r) ASSERT_EQ(word(big, records0 / 4 + 2 * r + 1), 0u) << r;
  for (uint32_t r = 4; r < 100; ++r) ASSERT_EQ(word(big, records0 / 4 + 2 * r + 1), 0u) << r;
  expectGuardIntact(big);

  EXPECT_EQ(word(refused, 2), 1u);  // INVALID
  EXPECT_EQ(word(refused, 3), 0u);
  for (uint32_t i = 48; i < 4096; ++i) ASSERT_EQ(refused.storage.mapped[i], 0xA5) << i;
}

TEST_F(LayerTest, MicromapDebugNamesStayInTheLayer) {
  auto setName = reinterpret_cast<PFN_vkSetDebugUtilsObjectNameEXT>(
      vkGetDeviceProcAddr(gpu().device, "vkSetDebugUtilsObjectNameEXT"));
  ASSERT_NE(setName, nullptr);
  Gpu::Mm m = gpu().micromap(256);
  VkDebugUtilsObjectNameInfoEXT ni{VK_STRUCTURE_TYPE_DEBUG_UTILS_OBJECT_NAME_INFO_EXT};
  ni.objectType = VK_OBJECT_TYPE_MICROMAP_EXT;
  ni.objectHandle = uint64_t(m.handle);
  ni.pObjectName = "leaf micromap";
  EXPECT_EQ(setName(gpu().device, &ni),
            VK_SUCCESS);  // the validation layer would reject the handle

  VkPrivateDataSlotCreateInfo si{VK_STRUCTURE_TYPE_PRIVATE_DATA_SLOT_CREATE_INFO};
  VkPrivateDataSlot slot;
  VK_CHECK(vkCreatePrivateDataSlot(gpu().device, &si, nullptr, &slot));
  VK_CHECK(
      vkSetPrivateData(gpu().device, VK_OBJECT_TYPE_MICROMAP_EXT, uint64_t(m.handle), slot, 42));
  uint64_t v = 0;
  vkGetPrivateData(gpu().device, VK_OBJECT_TYPE_MICROMAP_EXT, uint64_t(m.handle), slot, &v);
  EXPECT_EQ(v, 42u);
  vkDestroyPrivateDataSlot(gpu().device, slot, nullptr);
}

// A layer handle's private data goes with it: a micromap (or micromap query
// pool) created later at the same handle value reads 0, as a new object does.
TEST_F(LayerTest, PrivateDataDoesNotOutliveLayerHandles) {
  VkPrivateDataSlotCreateInfo si{VK_STRUCTURE_TYPE_PRIVATE_DATA_SLOT_CREATE_INFO};
  VkPrivateDataSlot slot;
  VK_CHECK(vkCreatePrivateDataSlot(gpu().device, &si, nullptr, &slot));
  Gpu::Mm storage = gpu().micromap(256);
  VkMicromapCreateInfoEXT ci{VK_STRUCTURE_TYPE_MICROMAP_CREATE_INFO_EXT};
  ci.buffer = storage.storage.buffer;
  ci.size = 256;
  ci.type = VK_MICROMAP_TYPE_OPACITY_MICROMAP_EXT;
  int reused = 0;
  for (int attempt = 0; attempt < 8; ++attempt) {
    VkMicromapEXT first = VK_NULL_HANDLE, second = VK_NULL_HANDLE;
    VK_CHECK(gpu().CreateMicromapEXT(gpu().device, &ci, nullptr, &first));
    VK_CHECK(vkSetPrivateData(gpu().device, VK_OBJECT_TYPE_MICROMAP_EXT, uint64_t(first), slot,
                              7 + attempt));
    gpu().DestroyMicromapEXT(gpu().device, first, nullptr);
    VK_CHECK(gpu().CreateMicromapEXT(gpu().device, &ci, nullptr, &second));
    uint64_t v = 1;
    vkGetPrivateData(gpu().device, VK_OBJECT_TYPE_MICROMAP_EXT, uint64_t(second), slot, &v);
    EXPECT_EQ(v, 0u) << "a new micromap reads the private data of a destroyed one";
    reused += second == first;
    gpu().DestroyMicromapEXT(gpu().device, second, nullptr);
  }

  VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  qi.queryType = VK_QUERY_TYPE_MICROMAP_COMPACTED_SIZE_EXT;
  qi.queryCount = 1;
  for (int attempt = 0; attempt < 8; ++attempt) {
    VkQueryPool first = VK_NULL_HANDLE, second = VK_NULL_HANDLE;
    VK_CHECK(vkCreateQueryPool(gpu().device, &qi, nullptr, &first));
    VK_CHECK(vkSetPrivateData(gpu().device, VK_OBJECT_TYPE_QUERY_POOL, uint64_t(first), slot,
                              7 + attempt));
    vkDestroyQueryPool(gpu().device, first, nullptr);
    VK_CHECK(vkCreateQueryPool(gpu().device, &qi, nullptr, &second));
    uint64_t v = 1;
    vkGetPrivateData(gpu().device, VK_OBJECT_TYPE_QUERY_POOL, uint64_t(second), slot, &v);
    EXPECT_EQ(v, 0u) << "a new query pool reads the private data of a destroyed one";
    reused += second == first;
    vkDestroyQueryPool(gpu().device, second, nullptr);
  }
  vkDestroyPrivateDataSlot(gpu().device, slot, nullptr);
  // Handles are the layer's heap addresses, which the allocator hands out
  // again; if none came back (a sanitizer's quarantine) nothing above was
  // checked, and the test must say so rather than pass.
  EXPECT_GT(reused, 0) << "no handle value came back: the stale-private-data check never ran";
}

}  // namespace

namespace {

// The extension's usage bits and stage bits reach the validation layer
// below translated (it would report bits of an extension the device lacks).
TEST_F(LayerTest, UsageAndStageBitsAreTranslated) {
  VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  bi.size = 4096;
  bi.usage = VK_BUFFER_USAGE_MICROMAP_STORAGE_BIT_EXT |
             VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT;
  VkDeviceBufferMemoryRequirements dr{VK_STRUCTURE_TYPE_DEVICE_BUFFER_MEMORY_REQUIREMENTS};
  dr.pCreateInfo = &bi;
  VkMemoryRequirements2 req{VK_STRUCTURE_TYPE_MEMORY_REQUIREMENTS_2};
  vkGetDeviceBufferMemoryRequirements(gpu().device, &dr, &req);
  EXPECT_GE(req.memoryRequirements.size, 4096u);
  EXPECT_NE(req.memoryRequirements.memoryTypeBits, 0u);

  // A micromap build signalled to a second submission through a semaphore
  // whose masks name the micromap build stage.
  std::mt19937 rng(6);
  Inputs in = makeInputs(rng, {{3, 1}, {2, 2}});
  VkSemaphoreCreateInfo si{VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
  VkSemaphore sem;
  VK_CHECK(vkCreateSemaphore(gpu().device, &si, nullptr, &sem));
  Gpu::Mm src = gpuBuild(gpu(), in);
  Gpu::Mm dst = gpu().micromap(src.size);
  VkCommandBuffer first = gpu().begin(), second = gpu().begin();
  barrier2(first, VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_WRITE_BIT,
           VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_READ_BIT_EXT);
  vkEndCommandBuffer(first);
  VkCopyMicromapInfoEXT ci{VK_STRUCTURE_TYPE_COPY_MICROMAP_INFO_EXT};
  ci.src = src.handle;
  ci.dst = dst.handle;
  ci.mode = VK_COPY_MICROMAP_MODE_CLONE_EXT;
  gpu().CmdCopyMicromapEXT(second, &ci);
  barrier2(second, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  vkEndCommandBuffer(second);
  VkSemaphoreSubmitInfo signal{VK_STRUCTURE_TYPE_SEMAPHORE_SUBMIT_INFO};
  signal.semaphore = sem;
  signal.stageMask = VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT;
  VkSemaphoreSubmitInfo wait = signal;
  VkCommandBufferSubmitInfo c1{VK_STRUCTURE_TYPE_COMMAND_BUFFER_SUBMIT_INFO};
  c1.commandBuffer = first;
  VkCommandBufferSubmitInfo c2 = c1;
  c2.commandBuffer = second;
  VkSubmitInfo2 s[2] = {{VK_STRUCTURE_TYPE_SUBMIT_INFO_2}, {VK_STRUCTURE_TYPE_SUBMIT_INFO_2}};
  s[0].commandBufferInfoCount = 1;
  s[0].pCommandBufferInfos = &c1;
  s[0].signalSemaphoreInfoCount = 1;
  s[0].pSignalSemaphoreInfos = &signal;
  s[1].waitSemaphoreInfoCount = 1;
  s[1].pWaitSemaphoreInfos = &wait;
  s[1].commandBufferInfoCount = 1;
  s[1].pCommandBufferInfos = &c2;
  VK_CHECK(vkQueueSubmit2(gpu().queue, 2, s, VK_NULL_HANDLE));
  vkQueueWaitIdle(gpu().queue);
  expectImage(dst, hostBuild(in));
  VkCommandBuffer both[] = {first, second};
  vkFreeCommandBuffers(gpu().device, gpu().pool, 2, both);
  vkDestroySemaphore(gpu().device, sem, nullptr);
}

}  // namespace

namespace {

// Two threads record builds at once (each with its own command pool, as
// Vulkan requires), one of them giving the histogram through ppUsageCounts.
TEST_F(LayerTest, ThreadsRecordBuildsAtOnce) {
  std::mt19937 rng(12);
  std::vector<Inputs> inputs;
  for (int i = 0; i < 2; ++i) {
    std::vector<std::pair<uint32_t, uint32_t>> tris;
    for (int k = 0; k < 120; ++k) tris.push_back({rng() % 5, 1 + rng() % 2});
    inputs.push_back(makeInputs(rng, tris));
  }
  struct Job {
    Gpu::Mm m;
    Buffer tri, data, scratch;
    VkCommandPool pool;
    VkCommandBuffer cb;
    std::vector<const VkMicromapUsageEXT*> pointers;
  };
  std::vector<Job> jobs(2);
  for (int i = 0; i < 2; ++i) {
    Job& j = jobs[i];
    const Inputs& in = inputs[i];
    VkMicromapBuildInfoEXT bi = buildInfo(in);
    VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
    gpu().GetMicromapBuildSizesEXT(gpu().device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR,
                                   &bi, &sizes);
    j.m = gpu().micromap(sizes.micromapSize);
    const VkBufferUsageFlags usage = VK_BUFFER_USAGE_MICROMAP_BUILD_INPUT_READ_ONLY_BIT_EXT;
    j.tri = gpu().buffer(in.triangles.size(), usage);
    j.data = gpu().buffer(in.data.size(), usage);
    j.scratch = gpu().buffer(sizes.buildScratchSize, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    std::memcpy(j.tri.mapped, in.triangles.data(), in.triangles.size());
    std::memcpy(j.data.mapped, in.data.data(), in.data.size());
    VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    vkCreateCommandPool(gpu().device, &pi, nullptr, &j.pool);
    VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO, nullptr, j.pool,
                                   VK_COMMAND_BUFFER_LEVEL_PRIMARY, 1};
    vkAllocateCommandBuffers(gpu().device, &ai, &j.cb);
    for (const auto& u : in.usage) j.pointers.push_back(&u);
  }
  auto record = [&](int i) {
    Job& j = jobs[i];
    VkMicromapBuildInfoEXT bi = buildInfo(inputs[i]);
    if (i == 1) {
      bi.pUsageCounts = nullptr;
      bi.ppUsageCounts = j.pointers.data();
    }
    bi.dstMicromap = j.m.handle;
    bi.triangleArray.deviceAddress = j.tri.address;
    bi.data.deviceAddress = j.data.address;
    bi.scratchData.deviceAddress = j.scratch.address;
    VkCommandBufferBeginInfo begin{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    vkBeginCommandBuffer(j.cb, &begin);
    for (int rep = 0; rep < 20; ++rep) {  // many records, to overlap the threads
      barrier2(j.cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT,
               VK_ACCESS_2_MICROMAP_READ_BIT_EXT | VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
               VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT);
      gpu().CmdBuildMicromapsEXT(j.cb, 1, &bi);
    }
    barrier2(j.cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
             VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
    vkEndCommandBuffer(j.cb);
  };
  std::thread a(record, 0), b(record, 1);
  a.join();
  b.join();
  for (int i = 0; i < 2; ++i) {
    VkCommandBufferSubmitInfo ci{VK_STRUCTURE_TYPE_COMMAND_BUFFER_SUBMIT_INFO};
    ci.commandBuffer = jobs[i].cb;
    VkSubmitInfo2 si{VK_STRUCTURE_TYPE_SUBMIT_INFO_2};
    si.commandBufferInfoCount = 1;
    si.pCommandBufferInfos = &ci;
    vkQueueSubmit2(gpu().queue, 1, &si, VK_NULL_HANDLE);
  }
  vkQueueWaitIdle(gpu().queue);
  for (int i = 0; i < 2; ++i) {
    SCOPED_TRACE("thread " + std::to_string(i));
    expectImage(jobs[i].m, hostBuild(inputs[i]));
    vkDestroyCommandPool(gpu().device, jobs[i].pool, nullptr);
  }
}

}  // namespace

namespace {

// A prerequisite the emulation cannot have (here: Vulkan 1.2, for
// bufferDeviceAddress and 8-bit storage) fails vkCreateDevice with
// VK_ERROR_FEATURE_NOT_PRESENT before the driver sees the request.
TEST(LayerPrerequisites, DeviceCreationFailsWithoutVulkan12) {
  setenv("VK_ADD_LAYER_PATH", OMMX_LAYER_DIR, 0);
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_1;
  const char* layers[] = {kOmmLayer};
  VkInstanceCreateInfo ii{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ii.pApplicationInfo = &app;
  ii.enabledLayerCount = 1;
  ii.ppEnabledLayerNames = layers;
  VkInstance instance;
  ASSERT_EQ(vkCreateInstance(&ii, nullptr, &instance), VK_SUCCESS);
  uint32_t n = 1;
  VkPhysicalDevice physical;
  vkEnumeratePhysicalDevices(instance, &n, &physical);
  ASSERT_EQ(n, 1u);
  const char* extensions[] = {
      VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME, VK_KHR_DEFERRED_HOST_OPERATIONS_EXTENSION_NAME,
      VK_KHR_BUFFER_DEVICE_ADDRESS_EXTENSION_NAME, VK_EXT_DESCRIPTOR_INDEXING_EXTENSION_NAME,
      VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME};
  const float priority = 1.0f;
  VkDeviceQueueCreateInfo qi{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  qi.queueCount = 1;
  qi.pQueuePriorities = &priority;
  VkDeviceCreateInfo di{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  di.queueCreateInfoCount = 1;
  di.pQueueCreateInfos = &qi;
  di.enabledExtensionCount = 5;
  di.ppEnabledExtensionNames = extensions;
  VkDevice device = VK_NULL_HANDLE;
  EXPECT_EQ(vkCreateDevice(physical, &di, nullptr, &device), VK_ERROR_FEATURE_NOT_PRESENT);
  if (device) vkDestroyDevice(device, nullptr);
  vkDestroyInstance(instance, nullptr);
}

}  // namespace

namespace {

// Two devices at once (each in its own instance) keep their own micromaps,
// pipelines and address maps.
TEST_F(LayerTest, TwoDevicesAtOnce) {
  Gpu other;
  ASSERT_TRUE(other.error.empty()) << other.error;
  std::mt19937 rng(99);
  Inputs a = makeInputs(rng, {{4, 2}, {1, 1}, {3, 1}});
  Inputs b = makeInputs(rng, {{2, 2}, {5, 1}});
  Gpu::Mm ma = gpuBuild(gpu(), a);
  Gpu::Mm mb = gpuBuild(other, b);
  expectImage(ma, hostBuild(a));
  expectImage(mb, hostBuild(b));
  other.destroyMicromaps();
}

}  // namespace
