// The layer takes modules and programs the way real toolchains and
// frameworks make them. Each module of the corpus (tests/CMakeLists.txt,
// ommx_layer_corpus: the trace shaders compiled by glslang for SPIR-V 1.3
// to 1.6, size-optimized, spirv-opt -O, with debug info, in scalar and
// std140 layouts, with buffer_reference reads, small and 64-bit integers,
// specialization constants, two entry points in one module, and ray tracing
// pipeline stages alike) runs through the layer on the conformance shape —
// micromaps built on the GPU (2- and 4-state, levels 0 to 9, every index
// type, special indices), every instance flag and ray flag — and every ray
// is compared with ommx core's rules. A case fails when the layer refuses
// the module (pipeline creation fails, or any message arrives) or when any
// answer differs. Some cases run on a framework-style device
// (GpuOptions::framework: maintenance5, buffer usage and pipeline flags in
// the maintenance5 structures).
//
// Not in the corpus: glslang 12's HLSL front end has no ray queries
// (RaytracingAccelerationStructure and RayQuery<> do not parse), so an HLSL
// port of the trace shader cannot be compiled with the packaged tools.
#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

#include <algorithm>
#include <cstring>
#include <mutex>
#include <ostream>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "harness.h"
#include "kCorpusPipelineDebugInfoAhitSpv.h"
#include "kCorpusPipelineDebugInfoChitSpv.h"
#include "kCorpusPipelineDebugInfoMissSpv.h"
#include "kCorpusPipelineDebugInfoRgenSpv.h"
#include "kCorpusPipelineHitAttributeVec3AhitSpv.h"
#include "kCorpusPipelineHitAttributeVec3ChitSpv.h"
#include "kCorpusPipelineHitAttributeVec3MissSpv.h"
#include "kCorpusPipelineHitAttributeVec3RgenSpv.h"
#include "kCorpusPipelineNonSemanticDebugInfoAhitSpv.h"
#include "kCorpusPipelineNonSemanticDebugInfoChitSpv.h"
#include "kCorpusPipelineNonSemanticDebugInfoMissSpv.h"
#include "kCorpusPipelineNonSemanticDebugInfoRgenSpv.h"
#include "kCorpusPipelineSizeOptimizedAhitSpv.h"
#include "kCorpusPipelineSizeOptimizedChitSpv.h"
#include "kCorpusPipelineSizeOptimizedMissSpv.h"
#include "kCorpusPipelineSizeOptimizedRgenSpv.h"
#include "kCorpusPipelineSpirv14AhitSpv.h"
#include "kCorpusPipelineSpirv14ChitSpv.h"
#include "kCorpusPipelineSpirv14MissSpv.h"
#include "kCorpusPipelineSpirv14OptimizedAhitSpv.h"
#include "kCorpusPipelineSpirv14OptimizedChitSpv.h"
#include "kCorpusPipelineSpirv14OptimizedMissSpv.h"
#include "kCorpusPipelineSpirv14OptimizedRgenSpv.h"
#include "kCorpusPipelineSpirv14RgenSpv.h"
#include "kCorpusPipelineSpirv15AhitSpv.h"
#include "kCorpusPipelineSpirv15ChitSpv.h"
#include "kCorpusPipelineSpirv15MissSpv.h"
#include "kCorpusPipelineSpirv15RgenSpv.h"
#include "kCorpusPipelineSpirv16AhitSpv.h"
#include "kCorpusPipelineSpirv16ChitSpv.h"
#include "kCorpusPipelineSpirv16MissSpv.h"
#include "kCorpusPipelineSpirv16RgenSpv.h"
#include "kCorpusTraceBufferReferenceSpv.h"
#include "kCorpusTraceDebugInfoSpv.h"
#include "kCorpusTraceNonSemanticDebugInfoSpv.h"
#include "kCorpusTraceSizeOptimizedSpv.h"
#include "kCorpusTraceSmallTypesSpv.h"
#include "kCorpusTraceSpecializedSpv.h"
#include "kCorpusTraceSpirv13OptimizedSpv.h"
#include "kCorpusTraceSpirv13Spv.h"
#include "kCorpusTraceSpirv15Spv.h"
#include "kCorpusTraceSpirv16ScalarSpv.h"
#include "kCorpusTraceSpirv16Spv.h"
#include "kCorpusTraceStd140Spv.h"
#include "kCorpusTraceTwoEntryPointsSpv.h"
#include "ommx/core/opacity_rules.h"  // oracle only
#include "rawvk/basics.h"
#include "traversal.h"

namespace {
using namespace ommx_layer_test;

struct CorpusCase {
  std::string name;
  Stage stage;
  TraceShaders shaders;
  GpuOptions gpu;
};
void PrintTo(const CorpusCase& c, std::ostream* os) { *os << c.name; }

// SPIR-V 1.6 compute modules (LocalSizeId) run with kShaderFeatures, which
// enables maintenance4 as a Vulkan 1.3 application of them must.

#define OMMX_PIPELINE(variant)                       \
  TraceShaders {                                     \
    .rgen = code(kCorpusPipeline##variant##RgenSpv), \
    .miss = code(kCorpusPipeline##variant##MissSpv), \
    .chit = code(kCorpusPipeline##variant##ChitSpv), \
    .ahit = code(kCorpusPipeline##variant##AhitSpv)  \
  }

const GpuOptions kPlain{};
const GpuOptions kShaderFeatures{.shaderFeatures = true};
const GpuOptions kFramework{.framework = true};

std::vector<CorpusCase> corpus() {
  const auto trace = [](auto& words, TraceShaders s = {}) {
    s.trace = code(words);
    return s;
  };
  return {
      {"Spirv13", Stage::kCompute, trace(kCorpusTraceSpirv13Spv), kPlain},
      {"Spirv15", Stage::kCompute, trace(kCorpusTraceSpirv15Spv), kPlain},
      {"Spirv16", Stage::kCompute, trace(kCorpusTraceSpirv16Spv), kShaderFeatures},
      {"SizeOptimized", Stage::kCompute, trace(kCorpusTraceSizeOptimizedSpv), kPlain},
      {"Spirv13Optimized", Stage::kCompute, trace(kCorpusTraceSpirv13OptimizedSpv), kPlain},
      {"DebugInfo", Stage::kCompute, trace(kCorpusTraceDebugInfoSpv), kPlain},
      {"NonSemanticDebugInfo", Stage::kCompute, trace(kCorpusTraceNonSemanticDebugInfoSpv),
       kShaderFeatures},
      {"Spirv16Scalar", Stage::kCompute, trace(kCorpusTraceSpirv16ScalarSpv, {.originStride = 12}),
       kShaderFeatures},
      {"Spirv16ScalarFramework", Stage::kCompute,
       trace(kCorpusTraceSpirv16ScalarSpv, {.originStride = 12}), kFramework},
      {"Std140", Stage::kCompute, trace(kCorpusTraceStd140Spv), kPlain},
      {"BufferReference", Stage::kCompute,
       trace(kCorpusTraceBufferReferenceSpv, {.pushOriginsAddress = true}), kPlain},
      {"SmallTypes", Stage::kCompute, trace(kCorpusTraceSmallTypesSpv), kShaderFeatures},
      {"Specialized", Stage::kCompute, trace(kCorpusTraceSpecializedSpv, {.specialized = true}),
       kPlain},
      {"TwoEntryPointsCompute", Stage::kCompute,
       TraceShaders{.trace = code(kCorpusTraceTwoEntryPointsSpv, "traceCompute")}, kPlain},
      {"TwoEntryPointsVertex", Stage::kVertex,
       TraceShaders{.trace = code(kCorpusTraceTwoEntryPointsSpv, "traceVertex")}, kPlain},
      // The harness's own modules (spirv-opt -O) from a framework-style program.
      {"HarnessModuleFramework", Stage::kCompute, {}, kFramework},
      {"PipelineSpirv14", Stage::kPipeline, OMMX_PIPELINE(Spirv14), kPlain},
      {"PipelineSpirv15", Stage::kPipeline, OMMX_PIPELINE(Spirv15), kPlain},
      {"PipelineSpirv16", Stage::kPipeline, OMMX_PIPELINE(Spirv16), kPlain},
      {"PipelineSizeOptimized", Stage::kPipeline, OMMX_PIPELINE(SizeOptimized), kPlain},
      {"PipelineSpirv14Optimized", Stage::kPipeline, OMMX_PIPELINE(Spirv14Optimized), kPlain},
      {"PipelineDebugInfo", Stage::kPipeline, OMMX_PIPELINE(DebugInfo), kPlain},
      {"PipelineNonSemanticDebugInfo", Stage::kPipeline, OMMX_PIPELINE(NonSemanticDebugInfo),
       kPlain},
      {"PipelineHitAttributeVec3", Stage::kPipeline, OMMX_PIPELINE(HitAttributeVec3), kPlain},
      {"PipelineSpirv16Framework", Stage::kPipeline, OMMX_PIPELINE(Spirv16), kFramework},
      {"PipelineHitAttributeVec3Framework", Stage::kPipeline, OMMX_PIPELINE(HitAttributeVec3),
       kFramework},
  };
}

class LayerCorpus : public LayerTest, public ::testing::WithParamInterface<CorpusCase> {
 protected:
  GpuOptions gpuOptions() const override { return GetParam().gpu; }
};

// The conformance shape at fewer levels and probes than
// LayerTraversal.EveryLevelFormatAndFlagCombination (each variant the same
// cases): 2-state level 0 (UINT32 indices, a special one), 4-state level 1
// (UINT16, a special one, opaque geometry), 2-state level 2 (no index
// buffer), 4-state level 9 (UINT32, baseTriangle 1, one triangle).
TEST_P(LayerCorpus, EveryRayAnswersAsTheRulesSay) {
  const CorpusCase& c = GetParam();
  Tracer tracer(gpu(), c.stage, /*inlineModule=*/false, c.shaders);
  ASSERT_EQ(tracer.moduleResult, VK_SUCCESS) << "vkCreateShaderModule";
  ASSERT_EQ(tracer.pipelineResult, VK_SUCCESS) << "the layer refused the module";
  std::mt19937 rng(23);
  std::set<ommx::CandidateOutcome> seen;
  const std::pair<uint32_t, uint32_t> cases[] = {{1, 0}, {2, 1}, {1, 2}, {2, 9}};
  for (auto [format, level] : cases) {
    const std::string what =
        c.name + ", " + (format == 1 ? "2-state" : "4-state") + " level " + std::to_string(level);
    const auto s = traceConformanceCase(gpu(), tracer, rng, format, level, 8, what);
    seen.insert(s.begin(), s.end());
    if (HasFailure()) return;
  }
  EXPECT_EQ(seen.size(), 4u) << "the rays should meet every outcome";
}

INSTANTIATE_TEST_SUITE_P(Modules, LayerCorpus, ::testing::ValuesIn(corpus()),
                         [](const ::testing::TestParamInfo<CorpusCase>& info) {
                           return info.param.name;
                         });

// A framework-style program end to end (maintenance5 device, buffer usage
// and ray tracing pipeline flags in the maintenance5 structures) with a debug
// messenger of its own: the conformance shape answers through a compute
// shader and a ray tracing pipeline, and the message the ommx layer emits
// for a micromap build whose scratch buffer is too small arrives through the
// program's messenger (as from the ommx layer, and as the harness's
// messenger sees it), not on stderr.
class LayerFrameworkProgram : public LayerTest {
 protected:
  GpuOptions gpuOptions() const override { return kFramework; }
};

struct Received {
  std::mutex mutex;
  std::vector<std::pair<std::string, std::string>> messages;  // message id name, text
};

VKAPI_ATTR VkBool32 VKAPI_CALL onProgramMessage(VkDebugUtilsMessageSeverityFlagBitsEXT,
                                                VkDebugUtilsMessageTypeFlagsEXT,
                                                const VkDebugUtilsMessengerCallbackDataEXT* data,
                                                void* user) {
  auto* received = static_cast<Received*>(user);
  std::lock_guard lock(received->mutex);
  received->messages.emplace_back(data->pMessageIdName ? data->pMessageIdName : "",
                                  data->pMessage ? data->pMessage : "");
  return VK_FALSE;
}

TEST_F(LayerFrameworkProgram, LayerMessagesArriveThroughTheProgramsMessenger) {
  Gpu& g = gpu();
  ::testing::internal::CaptureStderr();
  Received received;
  // The messenger a program creates: warnings and errors of every type.
  const rawvk::ValidationChain program(onProgramMessage, &received);
  VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;
  ASSERT_EQ(rawvk::createMessenger(g.instance, program.messenger, &messenger), VK_SUCCESS);

  std::mt19937 rng(29);
  {
    Tracer compute(g, Stage::kCompute);
    ASSERT_EQ(compute.pipelineResult, VK_SUCCESS);
    EXPECT_EQ(traceConformanceCase(g, compute, rng, 2, 4, 16, "compute shader").size(), 4u);
    Tracer pipeline(g, Stage::kPipeline);
    ASSERT_EQ(pipeline.pipelineResult, VK_SUCCESS);
    EXPECT_EQ(traceConformanceCase(g, pipeline, rng, 1, 3, 16, "ray tracing pipeline").size(), 4u);
  }

  // The build's scratch holds 4 bytes of the size query's buildScratchSize.
  const Inputs in = makeInputs(rng, {{3u, 2u}, {3u, 2u}});
  VkMicromapBuildInfoEXT bi = buildInfo(in);
  VkMicromapBuildSizesInfoEXT sizes{VK_STRUCTURE_TYPE_MICROMAP_BUILD_SIZES_INFO_EXT};
  g.GetMicromapBuildSizesEXT(g.device, VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, &bi,
                             &sizes);
  ASSERT_GT(sizes.buildScratchSize, 4u);
  Gpu::Mm m = g.micromap(sizes.micromapSize);
  [[maybe_unused]] const HostBuildInputs inputs = hostBuildInputs(g, in, m, 4, bi);
  VkCommandBuffer cb = g.begin();
  g.CmdBuildMicromapsEXT(cb, 1, &bi);
  barrier2(cb, VK_PIPELINE_STAGE_2_MICROMAP_BUILD_BIT_EXT, VK_ACCESS_2_MICROMAP_WRITE_BIT_EXT,
           VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  g.submit(cb);
  EXPECT_EQ(word(m, 2), 1u) << "the micromap should be built INVALID";
  rawvk::destroyMessenger(g.instance, messenger);
  const std::string stderrText = ::testing::internal::GetCapturedStderr();

  std::vector<std::string> fromLayer, all;
  for (const auto& [id, text] : received.messages) {
    if (id == kOmmLayer) fromLayer.push_back(text);
    VkDebugUtilsMessengerCallbackDataEXT d{
        VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CALLBACK_DATA_EXT};
    d.pMessageIdName = id.c_str();
    d.pMessage = text.c_str();
    if (!isUnknownMaintenance5Structure(d)) all.push_back(text);
  }
  ASSERT_EQ(fromLayer.size(), 1u) << "the ommx layer's messages through the program's messenger";
  EXPECT_NE(fromLayer[0].find("vkCmdBuildMicromapsEXT: scratchData does not hold the"),
            std::string::npos)
      << fromLayer[0];
  EXPECT_EQ(stderrText, "") << "nothing on stderr while the program has a messenger";
  std::lock_guard lock(gMessagesMutex);
  EXPECT_EQ(gMessages, all) << "the program's and the harness's messengers see the same messages";
  // The provoked message is expected; any other one fails in TearDown.
  gMessages.erase(std::remove(gMessages.begin(), gMessages.end(), fromLayer[0]), gMessages.end());
}

}  // namespace
