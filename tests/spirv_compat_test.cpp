// SPIR-V newer than the packaged SPIRV-Tools (2023.1) carried through the
// lowering, and validation with the caller's rules (ommx/passes/validation.h).
//
// The modules are assembled from text; what the 2023.1 assembler does not
// know is written as a placeholder instruction of the same shape and patched
// into the real words afterwards.
#include <gtest/gtest.h>

#include <spirv-tools/libspirv.hpp>

#include <algorithm>
#include <set>
#include <string>
#include <vector>

#include "ommx/passes/lower_ray_queries.h"
#include "ommx/passes/lower_ray_tracing.h"
#include "ommx/passes/validation.h"
#include "ray_query_asm.h"

using namespace ommx;
using ommx::test::kEmptyProceedLoopAsm;

namespace {

constexpr uint32_t kOpCapability = 17, kOpExtension = 10, kCapabilityInt64 = 11;
constexpr uint32_t kCapabilityRayQueryPositionFetchKHR = 5391;
constexpr uint32_t kOpRayQueryGetIntersectionTypeKHR = 4479;
constexpr uint32_t kOpRayQueryGetIntersectionTriangleVertexPositionsKHR = 5340;
constexpr uint32_t kOpRayQueryTerminateKHR = 4474;
constexpr uint32_t kUnknownOpcode = 65520;  // in no grammar

struct Shape {
  uint32_t version = 0x00010500u;
  bool positionFetch = false;      // capability 5391 and op 5340 (patched in)
  bool scalarBuffer = false;       // a uvec3[] storage buffer of ArrayStride 12
  bool unknownOnRayQuery = false;  // an unknown opcode whose operand is the ray query (patched)
};

// A compute shader tracing one ray query (a fused while(proceed) loop).
std::string text(const Shape& s) {
  const bool v14 = s.version >= 0x00010400u;
  std::string t = "OpCapability Shader\nOpCapability RayQueryKHR\n";
  if (s.positionFetch) t += "OpCapability Int64\n";  // -> RayQueryPositionFetchKHR
  t += "OpExtension \"SPV_KHR_ray_query\"\n";
  if (!v14) t += "OpExtension \"SPV_KHR_storage_buffer_storage_class\"\n";
  if (s.positionFetch) t += "OpExtension \"SPV_KHR_ray_tracing_position_fetch\"\n";
  t += "OpMemoryModel Logical GLSL450\nOpEntryPoint GLCompute %main \"main\"";
  if (v14) t += std::string(" %as %out %rq") + (s.scalarBuffer ? " %sbuf" : "");
  t += R"(
OpExecutionMode %main LocalSize 1 1 1
OpDecorate %as DescriptorSet 0
OpDecorate %as Binding 0
OpDecorate %outBlock Block
OpMemberDecorate %outBlock 0 Offset 0
OpDecorate %out DescriptorSet 0
OpDecorate %out Binding 1
)";
  if (s.scalarBuffer)
    t += R"(OpDecorate %sArr ArrayStride 12
OpDecorate %sBlock Block
OpMemberDecorate %sBlock 0 Offset 0
OpDecorate %sbuf DescriptorSet 0
OpDecorate %sbuf Binding 2
)";
  t += R"(%void = OpTypeVoid
%fn = OpTypeFunction %void
%bool = OpTypeBool
%uint = OpTypeInt 32 0
%float = OpTypeFloat 32
%v3float = OpTypeVector %float 3
%v3uint = OpTypeVector %uint 3
%uint_0 = OpConstant %uint 0
%uint_1 = OpConstant %uint 1
%uint_3 = OpConstant %uint 3
%uint_255 = OpConstant %uint 255
%float_0 = OpConstant %float 0
%float_1 = OpConstant %float 1
%origin = OpConstantComposite %v3float %float_0 %float_0 %float_0
%dir = OpConstantComposite %v3float %float_0 %float_0 %float_1
%v3uint_0 = OpConstantComposite %v3uint %uint_0 %uint_0 %uint_0
%arr = OpTypeArray %v3float %uint_3
%as_t = OpTypeAccelerationStructureKHR
%as_p = OpTypePointer UniformConstant %as_t
%as = OpVariable %as_p UniformConstant
%rq_t = OpTypeRayQueryKHR
%rq_p = OpTypePointer Private %rq_t
%rq = OpVariable %rq_p Private
%outBlock = OpTypeStruct %float
%out_p = OpTypePointer StorageBuffer %outBlock
%out = OpVariable %out_p StorageBuffer
%f_p = OpTypePointer StorageBuffer %float
)";
  if (s.scalarBuffer)
    t += R"(%sArr = OpTypeRuntimeArray %v3uint
%sBlock = OpTypeStruct %sArr
%sbuf_p = OpTypePointer StorageBuffer %sBlock
%sbuf = OpVariable %sbuf_p StorageBuffer
%v3uint_p = OpTypePointer StorageBuffer %v3uint
)";
  t += R"(%main = OpFunction %void None %fn
%entry = OpLabel
%acc = OpLoad %as_t %as
OpRayQueryInitializeKHR %rq %acc %uint_0 %uint_255 %origin %float_0 %dir %float_1
)";
  t += kEmptyProceedLoopAsm;
  if (s.unknownOnRayQuery) t += "OpRayQueryTerminateKHR %rq\n";  // -> the unknown opcode
  if (s.positionFetch)
    t += R"(%pos = OpRayQueryGetIntersectionTypeKHR %arr %rq %uint_1
%p0 = OpCompositeExtract %v3float %pos 0
%x = OpCompositeExtract %float %p0 0
)";
  else
    t += "%x = OpCopyObject %float %float_1\n";
  t += "%ptr = OpAccessChain %f_p %out %uint_0\nOpStore %ptr %x\n";
  if (s.scalarBuffer)
    t += "%sp = OpAccessChain %v3uint_p %sbuf %uint_0 %uint_0\nOpStore %sp %v3uint_0\n";
  t += "OpReturn\nOpFunctionEnd\n";
  return t;
}

spv_target_env assemblerEnv(uint32_t version) {
  switch (version) {
    case 0x00010300u:
      return SPV_ENV_UNIVERSAL_1_3;
    case 0x00010400u:
      return SPV_ENV_UNIVERSAL_1_4;
    case 0x00010600u:
      return SPV_ENV_UNIVERSAL_1_6;
  }
  return SPV_ENV_UNIVERSAL_1_5;
}

// The word offsets of the instructions with `opcode`.
std::vector<size_t> find(const std::vector<uint32_t>& words, uint32_t opcode) {
  std::vector<size_t> out;
  for (size_t at = 5; at < words.size() && (words[at] >> 16); at += words[at] >> 16)
    if ((words[at] & 0xFFFFu) == opcode) out.push_back(at);
  return out;
}

std::vector<uint32_t> assemble(const Shape& s) {
  spvtools::SpirvTools tools(assemblerEnv(s.version));
  std::string errors;
  tools.SetMessageConsumer([&](spv_message_level_t, const char*, const spv_position_t& p,
                               const char* m) { errors += std::to_string(p.line) + ": " + m; });
  std::vector<uint32_t> w;
  EXPECT_TRUE(tools.Assemble(text(s), &w, SPV_TEXT_TO_BINARY_OPTION_NONE)) << errors;
  if (s.positionFetch) {
    for (size_t at : find(w, kOpCapability))
      if (w[at + 1] == kCapabilityInt64) w[at + 1] = kCapabilityRayQueryPositionFetchKHR;
    const auto get = find(w, kOpRayQueryGetIntersectionTypeKHR);
    EXPECT_EQ(get.size(), 1u);
    for (size_t at : get) w[at] = 5u << 16 | kOpRayQueryGetIntersectionTriangleVertexPositionsKHR;
  }
  if (s.unknownOnRayQuery)
    for (size_t at : find(w, kOpRayQueryTerminateKHR)) w[at] = 2u << 16 | kUnknownOpcode;
  return w;
}

// Whether `needle` occurs in `hay` as a run of words.
bool contains(const std::vector<uint32_t>& hay, const std::vector<uint32_t>& needle) {
  return std::search(hay.begin(), hay.end(), needle.begin(), needle.end()) != hay.end();
}

std::vector<uint32_t> instructionAt(const std::vector<uint32_t>& w, size_t at) {
  return {w.begin() + at, w.begin() + at + (w[at] >> 16)};
}

std::multiset<std::string> extensions(const std::vector<uint32_t>& w) {
  std::multiset<std::string> out;
  for (size_t at : find(w, kOpExtension)) out.insert(reinterpret_cast<const char*>(&w[at + 1]));
  return out;
}

TEST(SpirvCompat, PositionFetchIsCarriedThroughWithANote) {
  const auto input = assemble({.positionFetch = true});
  const auto fetch = find(input, kOpRayQueryGetIntersectionTriangleVertexPositionsKHR);
  ASSERT_EQ(fetch.size(), 1u);
  const std::vector<uint32_t> fetchWords = instructionAt(input, fetch[0]);
  for (bool layer : {false, true}) {
    SCOPED_TRACE(layer ? "layer mode" : "table mode");
    LoweringOptions o;
    if (layer) o.backend = ommx::RegistryBackend{0x10000ull};
    auto r = lowerOpacityMicromaps(input, o);
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r->stats.initializeSites, 1u);
    EXPECT_EQ(r->stats.proceedSites, 1u);
    // The unknown instructions are in the output as they were.
    EXPECT_TRUE(contains(r->spirv, fetchWords));
    EXPECT_TRUE(
        contains(r->spirv, {2u << 16 | kOpCapability, kCapabilityRayQueryPositionFetchKHR}));
    const std::vector<uint32_t> extension = instructionAt(input, find(input, kOpExtension).back());
    EXPECT_TRUE(contains(r->spirv, extension));
    // SPIRV-Tools 2023.1 cannot validate the input: the note says so.
    ASSERT_EQ(r->notes.size(), 1u);
    EXPECT_NE(r->notes[0].find("validation for vulkan1.2 skipped"), std::string::npos)
        << r->notes[0];
    EXPECT_NE(r->notes[0].find("5391"), std::string::npos) << r->notes[0];
  }
}

TEST(SpirvCompat, AnUnknownOpcodeOnARayQueryIsRefusedWhereItIs) {
  const auto input = assemble({.unknownOnRayQuery = true});
  const auto at = find(input, kUnknownOpcode);
  ASSERT_EQ(at.size(), 1u);
  auto r = lowerOpacityMicromaps(input);
  ASSERT_FALSE(r.ok());
  const std::string rq = std::to_string(input[at[0] + 1]);
  EXPECT_NE(r.message().find("error: word " + std::to_string(at[0]) + " (Op<65520>"),
            std::string::npos)
      << r.message();
  EXPECT_NE(r.message().find("ray query %" + rq), std::string::npos) << r.message();
}

TEST(SpirvCompat, AnUnknownOpcodeElsewhereIsKeptInPlace) {
  // The same instruction reading a float constant instead of the ray query.
  auto input = assemble({.unknownOnRayQuery = true});
  const size_t at = find(input, kUnknownOpcode).at(0);
  const size_t store = find(input, 62 /* OpStore */).at(0);
  input[at + 1] = input[store + 2];  // %x, not a ray query
  const std::vector<uint32_t> unknown = instructionAt(input, at);
  auto r = lowerOpacityMicromaps(input);
  ASSERT_TRUE(r.ok()) << r.message();
  const auto out = find(r->spirv, kUnknownOpcode);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(instructionAt(r->spirv, out[0]), unknown);
  // Still between the ray query's last use and the store.
  const auto stores = find(r->spirv, 62);
  EXPECT_TRUE(std::any_of(stores.begin(), stores.end(), [&](size_t s) { return s > out[0]; }));
  EXPECT_EQ(r->notes.size(), 1u);
}

TEST(SpirvCompat, ScalarLayoutNeedsTheCallersRule) {
  const auto input = assemble({.scalarBuffer = true});
  {
    // Without the rule the input fails as much as the output: a note.
    auto r = lowerOpacityMicromaps(input);
    ASSERT_TRUE(r.ok()) << r.message();
    ASSERT_EQ(r->notes.size(), 1u);
    EXPECT_NE(r->notes[0].find("skipped"), std::string::npos) << r->notes[0];
    EXPECT_FALSE(validateSpirv(r->spirv, {}).ok());
  }
  LoweringOptions o;
  o.validation.scalarBlockLayout = true;
  auto r = lowerOpacityMicromaps(input, o);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_TRUE(r->notes.empty()) << r->notes[0];
  EXPECT_TRUE(validateSpirv(r->spirv, o.validation).ok());
}

TEST(SpirvCompat, Spirv16ValidatesAsVulkan13ByDefault) {
  EXPECT_EQ(resolveTargetEnv(TargetEnv::kAuto, 0x00010600u), TargetEnv::kVulkan1_3);
  EXPECT_EQ(resolveTargetEnv(TargetEnv::kAuto, 0x00010500u), TargetEnv::kVulkan1_2);
  EXPECT_EQ(resolveTargetEnv(TargetEnv::kAuto, 0x00010300u), TargetEnv::kVulkan1_2);
  EXPECT_EQ(resolveTargetEnv(TargetEnv::kVulkan1_1, 0x00010600u), TargetEnv::kVulkan1_1);
  const auto input = assemble({.version = 0x00010600u});
  auto r = lowerOpacityMicromaps(input);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_TRUE(r->notes.empty()) << r->notes[0];
  // vulkan1.2 rules refuse SPIR-V 1.6 outright, the input included: a note.
  LoweringOptions o;
  o.validation.targetEnv = TargetEnv::kVulkan1_2;
  auto v12 = lowerOpacityMicromaps(input, o);
  ASSERT_TRUE(v12.ok()) << v12.message();
  ASSERT_EQ(v12->notes.size(), 1u);
  EXPECT_NE(v12->notes[0].find("vulkan1.2"), std::string::npos) << v12->notes[0];
}

TEST(SpirvCompat, EveryVersionLowersValidlyInLayerMode) {
  for (uint32_t version : {0x00010300u, 0x00010400u, 0x00010500u, 0x00010600u}) {
    SCOPED_TRACE("SPIR-V 1." + std::to_string((version >> 8) & 0xFF));
    const auto input = assemble({.version = version});
    ValidationOptions rules;
    ASSERT_TRUE(validateSpirv(input, rules).ok()) << validateSpirv(input, rules).message();
    LoweringOptions o;
    o.backend = ommx::RegistryBackend{0x10000ull};
    auto r = lowerOpacityMicromaps(input, o);
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_TRUE(r->notes.empty()) << r->notes[0];
    EXPECT_EQ(r->spirv[1], version);
    Status v = validateSpirv(r->spirv, rules);
    EXPECT_TRUE(v.ok()) << v.message();
    // PhysicalStorageBuffer64 is core from 1.5 only.
    EXPECT_EQ(extensions(r->spirv).count("SPV_KHR_physical_storage_buffer"),
              version < 0x00010500u ? 1u : 0u);
  }
}

TEST(SpirvCompat, AnOutputFailureOnAValidInputIsAnOmmxDefect) {
  // validateLowering alone: a valid input and an output that is not.
  const auto input = assemble({});
  auto broken = input;
  broken[find(broken, 62 /* OpStore */).at(0) + 2] = input[3] - 1;  // not a defined id
  std::vector<std::string> notes;
  Status s = validateLowering(input, broken, {}, "the lowered module", notes);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind("error: ommx defect: the lowered module does not validate for "
                              "vulkan1.2 although the input does: word ",
                              0),
            0u)
      << s.message();
  EXPECT_TRUE(notes.empty());
  ValidationOptions off;
  off.validate = false;
  EXPECT_TRUE(validateLowering(input, broken, off, "the lowered module", notes).ok());
}

}  // namespace

// Found by the lowering fuzzer: capabilities the grammar does not know,
// one of them an OpCapability cut to its opcode word, reached the
// declaration clean-up, which read the missing operand. Either answer is
// fine; reading past an instruction is not (the same input is in the fuzz
// corpus, tests/data/fuzz/lower, replayed under AddressSanitizer).
TEST(SpirvCompat, ShortUnknownInstructionsAreNeverReadPast) {
  const std::vector<uint32_t> words = {0x07230203, 0x00010500, 0x0008000b, 0x00000075,
                                       0x00000000, 0x00020011, 0x07230203, 0x00010500,
                                       0x0008000b, 0x0000009b, 0x00000000, 0x00020011,
                                       0x00000001, 0x00000111, 0x02001100, 0x00117800};
  ommx::LoweringOptions options;
  options.validation.validate = false;
  auto r = ommx::lowerOpacityMicromaps(words, options);
  if (!r) {
    EXPECT_EQ(r.message().rfind("error: ", 0), 0u) << r.message();
  }
}

// Found by the lowering fuzzer: an unknown opcode before any other
// instruction landed among the capabilities, whose operand the ray-tracing
// lowering reads; such an instruction now opens the debug section, the first
// that may hold new instructions.
TEST(SpirvCompat, AnUnknownOpcodeBeforeTheDebugSectionOpensIt) {
  const std::vector<uint32_t> words = {0x07230203, 0x00010500, 0x0000000b,
                                       0x00080000, 0x00000000, 0x00010205};
  RayTracingStageOptions options;
  options.backend = ommx::TableBackend{.set = 1};
  options.validation.validate = false;
  auto r = RayTracingLowering().lowerStage(words, options);
  if (!r) {
    EXPECT_EQ(r.message().rfind("error: ", 0), 0u) << r.message();
  }
  auto q = lowerOpacityMicromaps(words, {.validation = {.validate = false}});
  ASSERT_TRUE(q.ok()) << q.message();
  EXPECT_EQ(q->spirv, words) << "a module with nothing to lower comes back as it was";
}
