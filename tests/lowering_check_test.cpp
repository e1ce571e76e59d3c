// The lowered modules' instructions, pinned: SPIR-V assembly in, the
// lowering's output disassembled and matched against `; CHECK:` lines
// (tests/support/spirv_check.h). And the passes' helper-library loader: a
// library that does not load (a build defect) is an error naming the
// library and everything it lacks, which RayQueryLowering::run and
// RayTracingLowering::lowerStage return instead of ending the process.
#include <gtest/gtest.h>

#include <set>
#include <string>
#include <vector>

#include "helper_library.h"
#include "ommx/passes/lower_ray_queries.h"
#include "ommx/passes/lower_ray_tracing.h"
#include "ray_query_asm.h"
#include "support/spirv_check.h"

using namespace ommx;
using ommx::test::assemble;
using ommx::test::kEmptyProceedLoopAsm;
using ommx::test::spirvMatches;

namespace {

// A compute shader tracing one ray query in `while (rayQueryProceedEXT(q))`,
// its flags TerminateOnFirstHit | Opaque | ForceOpacityMicromap2State.
std::string rayQueryShader(bool interfaces) {
  std::string t = R"(OpCapability Shader
OpCapability RayQueryKHR
OpExtension "SPV_KHR_ray_query"
OpMemoryModel Logical GLSL450
OpEntryPoint GLCompute %main "main")";
  if (interfaces) t += " %as %out %rq";
  t += R"(
OpExecutionMode %main LocalSize 1 1 1
OpName %main "main"
OpName %as "as"
OpName %out "out"
OpName %rq "rq"
OpName %body "body"
OpName %cont "cont"
OpName %merge "merge"
OpName %header "header"
OpName %cond "cond"
OpDecorate %as DescriptorSet 0
OpDecorate %as Binding 0
OpDecorate %outBlock Block
OpMemberDecorate %outBlock 0 Offset 0
OpDecorate %out DescriptorSet 0
OpDecorate %out Binding 1
%void = OpTypeVoid
%fn = OpTypeFunction %void
%bool = OpTypeBool
%uint = OpTypeInt 32 0
%float = OpTypeFloat 32
%v3float = OpTypeVector %float 3
%uint_0 = OpConstant %uint 0
%uint_1 = OpConstant %uint 1
%uint_255 = OpConstant %uint 255
%flags = OpConstant %uint 1029
%float_0 = OpConstant %float 0
%float_1 = OpConstant %float 1
%origin = OpConstantComposite %v3float %float_0 %float_0 %float_0
%dir = OpConstantComposite %v3float %float_0 %float_0 %float_1
%as_t = OpTypeAccelerationStructureKHR
%as_p = OpTypePointer UniformConstant %as_t
%as = OpVariable %as_p UniformConstant
%rq_t = OpTypeRayQueryKHR
%rq_p = OpTypePointer Private %rq_t
%rq = OpVariable %rq_p Private
%outBlock = OpTypeStruct %uint
%out_p = OpTypePointer StorageBuffer %outBlock
%out = OpVariable %out_p StorageBuffer
%u_p = OpTypePointer StorageBuffer %uint
%main = OpFunction %void None %fn
%entry = OpLabel
%acc = OpLoad %as_t %as
OpRayQueryInitializeKHR %rq %acc %flags %uint_255 %origin %float_0 %dir %float_1
)";
  t += kEmptyProceedLoopAsm;
  t += R"(%ci = OpRayQueryGetIntersectionInstanceCustomIndexKHR %uint %rq %uint_1
%ptr = OpAccessChain %u_p %out %uint_0
OpStore %ptr %ci
OpReturn
OpFunctionEnd
)";
  return t;
}

LoweringOptions tableAt(uint32_t set, uint32_t binding) {
  LoweringOptions o;
  o.backend = ommx::TableBackend{set, binding};
  return o;
}

}  // namespace

namespace {

// A hit stage of `model` with a vec2 hit attribute; an intersection shader
// reports one hit.
std::string hitShader(const char* model) {
  std::string t = R"(OpCapability RayTracingKHR
OpExtension "SPV_KHR_ray_tracing"
OpMemoryModel Logical GLSL450
OpEntryPoint )";
  t += model;
  t += R"( %main "main" %attr
OpName %main "main"
OpName %attr "attr"
OpName %entry "entry"
%void = OpTypeVoid
%fn = OpTypeFunction %void
%bool = OpTypeBool
%uint = OpTypeInt 32 0
%uint_0 = OpConstant %uint 0
%float = OpTypeFloat 32
%float_1 = OpConstant %float 1
%v2float = OpTypeVector %float 2
%attr_p = OpTypePointer HitAttributeKHR %v2float
%attr = OpVariable %attr_p HitAttributeKHR
%main = OpFunction %void None %fn
%entry = OpLabel
)";
  t += std::string(model) == "IntersectionKHR"
           ? "%hit = OpReportIntersectionKHR %bool %float_1 %uint_0\nOpReturn\nOpFunctionEnd\n"
           : "OpReturn\nOpFunctionEnd\n";
  return t;
}

// The id the module decorates `decoration` (e.g. "DescriptorSet 2").
std::string decoratedWith(const std::string& text, const std::string& decoration) {
  for (const auto& d : ommx::test::instructionsOf(text, "OpDecorate")) {
    std::string rest;
    for (size_t i = 2; i < d.size(); ++i) rest += (rest.empty() ? "" : " ") + d[i];
    if (rest == decoration) return d[1];
  }
  return "<none decorated " + decoration + ">";
}

// From SPIR-V 1.4 an entry point lists every global variable it uses: all
// the module-scope OpVariables (the modules here have one entry point).
void expectEveryGlobalInTheInterface(const std::vector<uint32_t>& words) {
  const std::string text = ommx::test::disassemble(words);
  const auto entryPoints = ommx::test::instructionsOf(text, "OpEntryPoint");
  ASSERT_EQ(entryPoints.size(), 1u) << text;
  const std::set<std::string> listed(entryPoints[0].begin() + 3, entryPoints[0].end());
  const std::string globals = text.substr(0, text.find("OpFunction"));
  size_t variables = 0;
  for (const auto& v : ommx::test::instructionsOf(globals, "OpVariable")) {
    EXPECT_TRUE(listed.count(v[0])) << v[0] << " (" << v[3] << ") is not in the interface";
    ++variables;
  }
  EXPECT_GT(variables, 3u);
}

}  // namespace

// `while (rayQueryProceedEXT(q))`: the driver's proceed stays the loop's
// condition, a filter block follows it and sends a skipped candidate to the
// continue block (docs/lowering.md, step 2). The flags are folded: the
// shadow keeps the application's, the driver gets them without Opaque and
// 0x400.
TEST(LoweringCheck, ProceedAsTheLoopConditionIsFusedWithTheLoop) {
  auto r = RayQueryLowering().run(assemble(rayQueryShader(true)), tableAt(2, 5));
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.fusedProceedSites, 1u);
  EXPECT_TRUE(spirvMatches(r->spirv, R"(
; CHECK: %rq = OpVariable {{%\w+}} Private
; CHECK: [[shadow:%\w+]] = OpVariable %_ptr_Private_uint Private{{$}}
; CHECK: %main = OpFunction %void
; CHECK: OpStore [[shadow]] %uint_1029
; CHECK-NEXT: OpRayQueryInitializeKHR %rq {{%\w+}} %uint_4 %uint_255
; CHECK: %cond = OpLabel
; CHECK-NEXT: [[flags:%\w+]] = OpLoad %uint [[shadow]]
; CHECK-NEXT: OpStore [[flagsArg:%\w+]] [[flags]]
; CHECK-NEXT: OpStore [[enabledArg:%\w+]] %true
; CHECK-NEXT: [[more:%\w+]] = OpRayQueryProceedKHR %bool %rq
; CHECK-NEXT: OpBranchConditional [[more]] [[filter:%\w+]] %merge
; CHECK-NEXT: [[filter]] = OpLabel
; CHECK-NEXT: [[deliver:%\w+]] = OpFunctionCall %bool %ommxFilterCandidate_rq1_u1_b1_ %rq [[flagsArg]] [[enabledArg]]
; CHECK-NEXT: OpBranchConditional [[deliver]] %body %cont
; CHECK-NEXT: %body = OpLabel
; CHECK-NEXT: OpBranch %cont
; CHECK-NEXT: %cont = OpLabel
; CHECK-NEXT: OpBranch %header
; CHECK-NEXT: %merge = OpLabel
; CHECK-NEXT: OpRayQueryGetIntersectionInstanceCustomIndexKHR %uint %rq %uint_1
; CHECK-NOT: OpRayQueryProceedKHR
; CHECK: OpFunctionEnd
)"));
}

// The table buffer's decorations are the binding asked for, and from SPIR-V
// 1.4 it and the helpers' caches join the interface; below 1.4 the
// interface stays the application's.
TEST(LoweringCheck, TableBindingDecorationsAndInterfaces) {
  auto r = RayQueryLowering().run(assemble(rayQueryShader(true)), tableAt(2, 5));
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_TRUE(r->stats.tableBound);
  const std::string text = ommx::test::disassemble(r->spirv);
  const std::string table = decoratedWith(text, "DescriptorSet 2");
  EXPECT_EQ(decoratedWith(text, "Binding 5"), table);
  EXPECT_TRUE(spirvMatches(
      r->spirv, "; CHECK: OpEntryPoint GLCompute %main \"main\" %as %out %rq {{.*}}" + table +
                    "{{( |$)}}\n"
                    "; CHECK: OpDecorate %as DescriptorSet 0\n"
                    "; CHECK-NEXT: OpDecorate %as Binding 0\n"
                    "; CHECK: OpDecorate %out DescriptorSet 0\n"
                    "; CHECK-NEXT: OpDecorate %out Binding 1\n"
                    "; CHECK: OpDecorate " +
                    table +
                    " DescriptorSet 2\n"
                    "; CHECK-NEXT: OpDecorate " +
                    table +
                    " Binding 5\n"
                    "; CHECK-NOT: DescriptorSet\n"
                    "; CHECK: " +
                    table + " = OpVariable {{%\\w+}} StorageBuffer\n"));
  expectEveryGlobalInTheInterface(r->spirv);

  auto old = RayQueryLowering().run(assemble(rayQueryShader(false), 0x00010300u), tableAt(2, 5));
  ASSERT_TRUE(old.ok()) << old.message();
  EXPECT_TRUE(spirvMatches(old->spirv, R"(
; CHECK: OpEntryPoint GLCompute %main "main"{{$}}
; CHECK: DescriptorSet 2
)"));
}

// Layer mode: no descriptor, the registry's address baked in as the
// constants of its two words (0x87654300, 0x1234), PhysicalStorageBuffer64
// addressing, and the custom index read from the registry.
TEST(LoweringCheck, LayerModeBakesTheRegistryAddress) {
  LoweringOptions o;
  o.backend = ommx::RegistryBackend{0x0000123487654300ull};
  auto r = RayQueryLowering().run(assemble(rayQueryShader(true)), o);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.customIndexSites, 1u);
  EXPECT_EQ(r->stats.fusedProceedSites, 1u);
  EXPECT_TRUE(spirvMatches(r->spirv, R"(
; CHECK: OpCapability PhysicalStorageBufferAddresses
; CHECK-NOT: OpCapability Int64
; CHECK: OpMemoryModel PhysicalStorageBuffer64 GLSL450
; CHECK: OpDecorate %out Binding 1
; CHECK-NOT: DescriptorSet
; CHECK-NOT: SpecId
; CHECK-DAG: [[lo:%\w+]] = OpConstant %uint 2271560448
; CHECK-DAG: [[hi:%\w+]] = OpConstant %uint 4660
; CHECK: {{%\w+}} = OpConstantComposite %v2uint [[lo]] [[hi]]
; CHECK-NOT: OpSpecConstant
; CHECK: %main = OpFunction
; CHECK: OpBranchConditional {{%\w+}} {{%\w+}} %merge
; CHECK-NEXT: {{%\w+}} = OpLabel
; CHECK-NEXT: OpFunctionCall %bool %ommxFilterCandidate_rq1_u1_b1_ %rq
; CHECK: %merge = OpLabel
; CHECK-NEXT: [[ci:%\w+]] = OpFunctionCall %int %ommxCommittedCustomIndex_rq1_ %rq
; CHECK-NEXT: {{%\w+}} = OpBitcast %uint [[ci]]
; CHECK-NOT: OpRayQueryGetIntersectionInstanceCustomIndexKHR
; CHECK: OpFunctionEnd
)"));
  expectEveryGlobalInTheInterface(r->spirv);
}

namespace {
RayTracingStageOptions stageTableAt(uint32_t set, uint32_t binding) {
  RayTracingStageOptions o;
  o.backend = ommx::TableBackend{set, binding};
  return o;
}
}  // namespace

// The any-hit prologue: the candidate's values and the barycentrics from the
// hit attribute go to ommxAnyHitOutcome, whose outcome switches: ignored (0)
// and culled (1) ignore the intersection, opaque (2) returns (accepted
// without running the application's any-hit), non-opaque runs the body.
TEST(LoweringCheck, AnyHitPrologue) {
  auto r = RayTracingLowering().lowerStage(assemble(hitShader("AnyHitKHR")), stageTableAt(1, 0));
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.anyHitPrologues, 1u);
  EXPECT_TRUE(r->stats.barycentricsRead);
  EXPECT_TRUE(spirvMatches(r->spirv, R"(
; CHECK: OpEntryPoint AnyHitNV %main "main" %attr
; CHECK-DAG: OpDecorate [[table:%\w+]] DescriptorSet 1
; CHECK-DAG: OpDecorate [[table]] Binding 0
; CHECK-DAG: OpDecorate [[custom:%\w+]] BuiltIn InstanceCustomIndexNV
; CHECK-DAG: OpDecorate %gl_InstanceID BuiltIn InstanceId
; CHECK-DAG: OpDecorate [[geometry:%\w+]] BuiltIn RayGeometryIndexKHR
; CHECK-DAG: OpDecorate %gl_PrimitiveID BuiltIn PrimitiveId
; CHECK-DAG: OpDecorate [[kind:%\w+]] BuiltIn HitKindNV
; CHECK-DAG: OpDecorate [[incoming:%\w+]] BuiltIn IncomingRayFlagsNV
; CHECK: %main = OpFunction %void
; CHECK-NEXT: OpLabel
; CHECK: OpLoad %uint [[custom]]
; CHECK-NEXT: OpLoad %uint %gl_InstanceID
; CHECK-NEXT: OpLoad %uint [[geometry]]
; CHECK-NEXT: OpLoad %uint %gl_PrimitiveID
; CHECK-NEXT: OpAccessChain %_ptr_HitAttributeNV_float %attr %uint_0
; CHECK-NEXT: OpLoad %float
; CHECK-NEXT: OpAccessChain %_ptr_HitAttributeNV_float %attr %uint_1
; CHECK-NEXT: OpLoad %float
; CHECK-NEXT: OpCompositeConstruct %v2float
; CHECK-NEXT: OpLoad %uint [[kind]]
; CHECK-NEXT: OpLoad %uint [[incoming]]
; CHECK: [[outcome:%\w+]] = OpFunctionCall %uint %ommxAnyHitOutcome_{{\w+}}
; CHECK-NEXT: OpSelectionMerge %entry None
; CHECK-NEXT: OpSwitch [[outcome]] %entry 0 [[ignore:%\w+]] 1 [[ignore]] 2 [[accept:%\w+]]
; CHECK-NEXT: [[ignore]] = OpLabel
; CHECK-NEXT: OpIgnoreIntersectionKHR
; CHECK-NEXT: [[accept]] = OpLabel
; CHECK-NEXT: OpReturn
; CHECK-NEXT: %entry = OpLabel
; CHECK-NEXT: OpReturn
; CHECK-NEXT: OpFunctionEnd
)"));
  expectEveryGlobalInTheInterface(r->spirv);
}

// The intersection prologue: a culled AABB (outcome 1) returns before the
// application's code, so it reports nothing.
TEST(LoweringCheck, IntersectionPrologue) {
  auto r =
      RayTracingLowering().lowerStage(assemble(hitShader("IntersectionKHR")), stageTableAt(1, 0));
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.intersectionPrologues, 1u);
  EXPECT_TRUE(spirvMatches(r->spirv, R"(
; CHECK: OpEntryPoint IntersectionNV %main "main" %attr
; CHECK-DAG: OpDecorate [[table:%\w+]] DescriptorSet 1
; CHECK-DAG: OpDecorate [[table]] Binding 0
; CHECK-DAG: OpDecorate [[custom:%\w+]] BuiltIn InstanceCustomIndexNV
; CHECK-DAG: OpDecorate %gl_InstanceID BuiltIn InstanceId
; CHECK-DAG: OpDecorate [[geometry:%\w+]] BuiltIn RayGeometryIndexKHR
; CHECK-DAG: OpDecorate [[incoming:%\w+]] BuiltIn IncomingRayFlagsNV
; CHECK: %main = OpFunction %void
; CHECK-NEXT: OpLabel
; CHECK: OpLoad %uint [[custom]]
; CHECK-NEXT: OpLoad %uint %gl_InstanceID
; CHECK-NEXT: OpLoad %uint [[geometry]]
; CHECK-NEXT: OpLoad %uint [[incoming]]
; CHECK: [[outcome:%\w+]] = OpFunctionCall %uint %ommxIntersectionOutcome_{{\w+}}
; CHECK-NEXT: [[culled:%\w+]] = OpIEqual %bool [[outcome]] %uint_1
; CHECK-NEXT: OpSelectionMerge %entry None
; CHECK-NEXT: OpBranchConditional [[culled]] [[skip:%\w+]] %entry
; CHECK-NEXT: [[skip]] = OpLabel
; CHECK-NEXT: OpReturn
; CHECK-NEXT: %entry = OpLabel
; CHECK-NEXT: OpReportIntersectionKHR %bool %float_1 %uint_0
; CHECK-NEXT: OpReturn
; CHECK-NEXT: OpFunctionEnd
)"));
  expectEveryGlobalInTheInterface(r->spirv);
}

// ---- The helper-library loader ----------------------------------------------

TEST(HelperLibrary, ALibraryLackingHelpersNamesItAndWhatIsMissing) {
  const auto words = test::assemble(R"(OpCapability Shader
OpMemoryModel Logical GLSL450
OpEntryPoint GLCompute %main "main"
OpExecutionMode %main LocalSize 1 1 1
OpName %main "main("
%void = OpTypeVoid
%fn = OpTypeFunction %void
%main = OpFunction %void None %fn
%entry = OpLabel
OpReturn
OpFunctionEnd
)");
  auto tables = spirv::loadHelperLibrary(words, spirv::Backend::kTables, "kBroken");
  ASSERT_FALSE(tables.ok());
  EXPECT_EQ(tables.message().rfind("error: the helper library kBroken lacks ommxRayQueryProceed, "
                                   "ommxFilterCandidate, ",
                                   0),
            0u)
      << tables.message();
  for (const char* what : {"ommxCommittedCustomIndex", "a ray-query parameter",
                           "the OmmxTables variable", "an ommx build defect"})
    EXPECT_NE(tables.message().find(what), std::string::npos) << tables.message();

  spirv::LibraryRequest request;
  request.name = "kBrokenRegistry";
  request.backend = spirv::Backend::kRegistry;
  request.functions = {"main", "ommxAnyHitOutcome"};
  auto registry = spirv::loadLibrary(words, request);
  ASSERT_FALSE(registry.ok());
  EXPECT_EQ(
      registry.message(),
      "error: the helper library kBrokenRegistry lacks ommxAnyHitOutcome, the spec constant "
      "ommxRegistryAddressLo, the spec constant ommxRegistryAddressHi (an ommx build defect)");
}

TEST(HelperLibrary, ALibraryThatDoesNotParseNamesIt) {
  const std::vector<uint32_t> garbage = {0x07230203u, 0x00010500u, 0, 10, 0, 0xFFFF0001u};
  auto r = spirv::loadHelperLibrary(garbage, spirv::Backend::kTables, "kGarbage");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message().rfind("error: the helper library kGarbage does not parse", 0), 0u)
      << r.message();
}

// The embedded libraries load: the passes run.
TEST(HelperLibrary, TheEmbeddedLibrariesLoad) {
  const auto words = test::assemble(R"(OpCapability Shader
OpMemoryModel Logical GLSL450
OpEntryPoint GLCompute %main "main"
OpExecutionMode %main LocalSize 1 1 1
%void = OpTypeVoid
%fn = OpTypeFunction %void
%main = OpFunction %void None %fn
%entry = OpLabel
OpReturn
OpFunctionEnd
)");
  auto r = RayQueryLowering().run(words);
  EXPECT_TRUE(r.ok()) << r.message();
}
