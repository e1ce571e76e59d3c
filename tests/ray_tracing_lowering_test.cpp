// The ray-tracing lowering on the CPU: what each stage gets, what the pipeline
// entry point changes and keeps, and the refusals (docs/ray-tracing.md).
#include <gtest/gtest.h>

#include <spirv/unified1/spirv.h>

#include "ommx/constants.h"
#include "ommx/passes/lower_ray_tracing.h"
#include "ray_tracing_stage_sources.h"

using namespace ommx;
using namespace ommx::test;

namespace {

RayTracingStageOptions atSet1() {
  RayTracingStageOptions o;
  o.backend = ommx::TableBackend{1, 0};
  return o;
}

// The value of every OpConstant the module defines, by result id.
std::map<uint32_t, uint32_t> constants(const std::vector<uint32_t>& w) {
  std::map<uint32_t, uint32_t> out;
  for (size_t at = 5; at < w.size(); at += w[at] >> 16)
    if ((w[at] & 0xFFFF) == SpvOpConstant && (w[at] >> 16) == 4) out[w[at + 2]] = w[at + 3];
  return out;
}

// The flags operands of every OpTraceRayKHR.
std::vector<uint32_t> traceFlagOperands(const std::vector<uint32_t>& w) {
  std::vector<uint32_t> out;
  for (size_t at = 5; at < w.size(); at += w[at] >> 16)
    if ((w[at] & 0xFFFF) == SpvOpTraceRayKHR) out.push_back(w[at + 2]);
  return out;
}

}  // namespace

TEST(RayTracingLowering, EachStageGetsItsRewrite) {
  struct Case {
    const char* file;
    uint32_t trace, incoming, anyHit, intersection, hitIndices;
    bool table;
  } cases[] = {{"rt/omm_pipeline.rgen", 1, 0, 0, 0, 0, false},
               {"rt/omm_pipeline.rmiss", 0, 2, 0, 0, 0, false},  // two reads
               // gl_PrimitiveID and gl_GeometryIndexEXT: the application's values
               {"rt/omm_pipeline.rchit", 0, 1, 0, 0, 2, true},
               {"rt/omm_pipeline.rahit", 0, 1, 1, 0, 0, true},
               {"rt/omm_pipeline.rint", 0, 1, 0, 1, 0, true}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    auto r = rayTracingLowering().lowerStage(compileStageFile(c.file), atSet1());  // validates
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r->stats.traceRaySites, c.trace);
    EXPECT_EQ(r->stats.incomingFlagReads, c.incoming);
    EXPECT_EQ(r->stats.anyHitPrologues, c.anyHit);
    EXPECT_EQ(r->stats.intersectionPrologues, c.intersection);
    EXPECT_EQ(r->stats.hitIndexReads, c.hitIndices);
    EXPECT_EQ(r->stats.tableBound, c.table);
    if (c.table) {
      EXPECT_EQ(std::get<ommx::TableBinding>(r->stats.backend).set, 1u);
    }
  }
}

// A constant 0x400 never reaches the driver: it rides in the carrier bit.
TEST(RayTracingLowering, ConstantForce2StateIsCarriedNotTraced) {
  auto r = rayTracingLowering().lowerStage(compileStageFile("stages/trace_2state.rgen"), atSet1());
  ASSERT_TRUE(r.ok()) << r.message();
  const auto flags = traceFlagOperands(r->spirv);
  ASSERT_EQ(flags.size(), 1u);
  const auto values = constants(r->spirv);
  ASSERT_TRUE(values.count(flags[0])) << "the folded flags should stay a constant";
  EXPECT_EQ(values.at(flags[0]) & OMMX_RAY_FLAGS_EMULATED, 0u);
  EXPECT_EQ(values.at(flags[0]), uint32_t(OMMX_RAY_FORCE_2_STATE) << 16);
  // And the extension's declarations are gone.
  for (size_t at = 5; at < r->spirv.size(); at += r->spirv[at] >> 16)
    if ((r->spirv[at] & 0xFFFF) == SpvOpCapability) {
      EXPECT_NE(r->spirv[at + 1], uint32_t(OMMX_SPV_CAPABILITY_RAY_TRACING_OPACITY_MICROMAP));
    }
}

TEST(RayTracingLowering, AnyHitWithoutHitAttributeGetsOne) {
  auto r = rayTracingLowering().lowerStage(compileStage(R"(#version 460
#extension GL_EXT_ray_tracing : require
layout(location = 0) rayPayloadInEXT uint payload;
void main() { payload = 1u; })",
                                                        "rahit"),
                                           atSet1());
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.anyHitPrologues, 1u);
}

namespace {

// An any-hit shader declaring `declaration` (a hit attribute named `hit`)
// whose body reads `use` (a float expression of it).
std::vector<uint32_t> anyHitWith(const std::string& declaration, const std::string& use) {
  return compileStage(R"(#version 460
#extension GL_EXT_ray_tracing : require
layout(location = 0) rayPayloadInEXT float payload;
)" + declaration +
                          "\nvoid main() { payload = " + use + "; }",
                      "rahit");
}

// The pointee type of the module's HitAttributeKHR variable (0: none), and
// the opcode and operands of that type.
std::vector<uint32_t> hitAttributeType(const std::vector<uint32_t>& w) {
  std::map<uint32_t, std::vector<uint32_t>> defs;
  uint32_t pointer = 0;
  for (size_t at = 5; at < w.size(); at += w[at] >> 16) {
    const uint32_t op = w[at] & 0xFFFF, count = w[at] >> 16;
    if (op >= SpvOpTypeVoid && op <= SpvOpTypeForwardPointer)
      defs[w[at + 1]] = std::vector<uint32_t>(w.begin() + at, w.begin() + at + count);
    if (op == SpvOpVariable && w[at + 3] == SpvStorageClassHitAttributeKHR) pointer = w[at + 1];
  }
  if (!pointer) return {};
  std::vector<uint32_t> t = defs[defs[pointer][3]];
  t.erase(t.begin() + 1);  // the result id
  return t;
}

}  // namespace

// For a triangle hit the attribute's first eight bytes are the barycentrics,
// whatever its type: every declaration whose first two 32-bit scalars sit
// there is lowered (and valid), the prologue reading them; the attribute's
// type is unchanged. vec3 is what the Vulkan CTS and most samples declare.
TEST(RayTracingLowering, HitAttributesThatBeginWithTheBarycentrics) {
  for (const char* declaration :
       {"hitAttributeEXT vec2 hit;", "hitAttributeEXT vec3 hit;", "hitAttributeEXT vec4 hit;",
        "hitAttributeEXT float hit[2];", "hitAttributeEXT float hit[3];",
        "hitAttributeEXT ivec2 hit;", "hitAttributeEXT mat2 hit;",
        "struct A { vec2 barycentrics; }; hitAttributeEXT A hit;",
        "struct A { float u; float v; }; hitAttributeEXT A hit;",
        "struct A { vec3 normal; float t; }; hitAttributeEXT A hit;",
        "struct A { int id; float v; }; hitAttributeEXT A hit;",
        "struct B { vec2 uv; }; struct A { B b; int id; }; hitAttributeEXT A hit;",
        "struct A { float uv[2]; }; hitAttributeEXT A hit;"}) {
    SCOPED_TRACE(declaration);
    const auto in = anyHitWith(declaration, "1.0");
    auto r = rayTracingLowering().lowerStage(in, atSet1());
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r->stats.anyHitPrologues, 1u);
    EXPECT_TRUE(r->stats.barycentricsRead);
    EXPECT_FALSE(r->stats.hitAttributeWidened);
    EXPECT_EQ(hitAttributeType(r->spirv), hitAttributeType(in));
  }
}

// A lone 32-bit scalar holds only the first barycentric: the variable
// becomes a vec2 and the application's reads its .x (bitcast for an int),
// which is what the scalar held natively. Valid, and the value the
// application reads is the first component of the attribute.
TEST(RayTracingLowering, AScalarHitAttributeIsWidened) {
  for (auto [declaration, use] : {std::pair{"hitAttributeEXT float hit;", "hit"},
                                  std::pair{"hitAttributeEXT int hit;", "float(hit)"},
                                  std::pair{"hitAttributeEXT uint hit;", "uintBitsToFloat(hit)"}}) {
    SCOPED_TRACE(declaration);
    auto r = rayTracingLowering().lowerStage(anyHitWith(declaration, use), atSet1());
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_TRUE(r->stats.hitAttributeWidened);
    const auto type = hitAttributeType(r->spirv);
    ASSERT_EQ(type.size(), 3u);  // OpTypeVector %float 2
    EXPECT_EQ(type[0] & 0xFFFF, uint32_t(SpvOpTypeVector));
    EXPECT_EQ(type[2], 2u);
  }
}

// Types whose second scalar's offset depends on the driver's layout, or
// that begin with no 32-bit scalar, are refused where the barycentrics are
// needed, naming the variable; where they are not (a pipeline without
// micromaps, an any-hit only procedural groups name) the same modules are
// lowered with the attribute untouched and no read of it.
TEST(RayTracingLowering, HitAttributesReadOnlyWhereTheBarycentricsAreNeeded) {
  for (auto [declaration, use] :
       {std::pair{"struct A { float t; vec3 normal; }; hitAttributeEXT A hit;", "hit.t"},
        std::pair{"struct A { float t; }; hitAttributeEXT A hit;", "hit.t"},
        std::pair{"struct A { bool b; vec2 uv; }; hitAttributeEXT A hit;", "hit.uv.x"},
        std::pair{"hitAttributeEXT bool hit;", "hit ? 1.0 : 0.0"}}) {
    SCOPED_TRACE(declaration);
    const auto in = anyHitWith(declaration, use);
    auto refused = rayTracingLowering().lowerStage(in, atSet1());
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.message().find("OpVariable"), std::string::npos) << refused.message();
    EXPECT_NE(refused.message().find("does not begin with two 32-bit scalars"), std::string::npos)
        << refused.message();
    for (bool micromaps : {false, true}) {
      RayTracingStageOptions o = atSet1();
      o.micromapsEnabled = micromaps;
      o.triangleHits = !micromaps;  // micromaps on: only procedural groups name it
      auto r = rayTracingLowering().lowerStage(in, o);
      ASSERT_TRUE(r.ok()) << r.message();
      EXPECT_EQ(r->stats.anyHitPrologues, 1u);
      EXPECT_FALSE(r->stats.barycentricsRead);
      EXPECT_EQ(hitAttributeType(r->spirv), hitAttributeType(in));
    }
  }
}

TEST(RayTracingLowering, RefusesWhatItCannotLower) {
  auto structAttribute = rayTracingLowering().lowerStage(compileStage(R"(#version 460
#extension GL_EXT_ray_tracing : require
struct Sphere { float t; vec3 normal; };
hitAttributeEXT Sphere hit;
void main() { if (hit.t > 1.0) ignoreIntersectionEXT; })",
                                                                      "rahit"),
                                                         atSet1());
  ASSERT_FALSE(structAttribute.ok());
  EXPECT_NE(structAttribute.message().find("OpVariable"), std::string::npos)
      << structAttribute.message();
  EXPECT_NE(structAttribute.message().find("does not begin with two 32-bit scalars"),
            std::string::npos)
      << structAttribute.message();

  auto nv = rayTracingLowering().lowerStage(compileStage(R"(#version 460
#extension GL_NV_ray_tracing : require
layout(set = 0, binding = 0) uniform accelerationStructureNV scene;
layout(location = 0) rayPayloadNV uint payload;
void main() { traceNV(scene, 0u, 0xFFu, 0u, 0u, 0u, vec3(0), 0.0, vec3(0, 0, 1), 1.0, 0); })",
                                                         "rgen"),
                                            atSet1());
  ASSERT_FALSE(nv.ok());
  EXPECT_NE(nv.message().find("SPV_NV_ray_tracing"), std::string::npos) << nv.message();

  auto compute = rayTracingLowering().lowerStage(compileStageFile("omm_shape.comp"), atSet1());
  ASSERT_FALSE(compute.ok());
  EXPECT_NE(compute.message().find("not a ray-tracing stage"), std::string::npos)
      << compute.message();
}

namespace {

constexpr uint32_t kUnused = VK_SHADER_UNUSED_KHR;

struct Spirv {
  std::vector<uint32_t> rgen = compileStageFile("rt/omm_pipeline.rgen");
  std::vector<uint32_t> rmiss = compileStageFile("rt/omm_pipeline.rmiss");
  std::vector<uint32_t> rchit = compileStageFile("rt/omm_pipeline.rchit");
  std::vector<uint32_t> rahit = compileStageFile("rt/omm_pipeline.rahit");
  std::vector<uint32_t> rint = compileStageFile("rt/omm_pipeline.rint");
  // A miss shader using descriptor set 2.
  std::vector<uint32_t> rmissSet2 = compileStage(R"(#version 460
#extension GL_EXT_ray_tracing : require
layout(set = 2, binding = 0, std430) buffer Out { uint v[]; };
layout(location = 0) rayPayloadInEXT uint payload;
void main() { v[0] = gl_IncomingRayFlagsEXT; })",
                                                 "rmiss");
};

const Spirv& spirv() {
  static Spirv s;
  return s;
}

RayTracingPipelineInput pipeline() {
  RayTracingPipelineInput in;
  in.flags = kPipelineCreateRayTracingOpacityMicromap | VK_PIPELINE_CREATE_LIBRARY_BIT_KHR;
  in.stages = {{VK_SHADER_STAGE_RAYGEN_BIT_KHR, spirv().rgen},
               {VK_SHADER_STAGE_MISS_BIT_KHR, spirv().rmiss},
               {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, spirv().rchit},
               {VK_SHADER_STAGE_ANY_HIT_BIT_KHR, spirv().rahit},
               {VK_SHADER_STAGE_INTERSECTION_BIT_KHR, spirv().rint}};
  in.groups = {
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, kUnused, kUnused, kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, kUnused, kUnused, kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, 2, 3, kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, 2, kUnused,
                  kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, kUnused,
                  kUnused, kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, kUnused, 2, kUnused,
                  4)};
  return in;
}

}  // namespace

TEST(RayTracingLowering, PipelineKeepsGroupsAndSuppliesAnyHit) {
  RayTracingPipelineInput in = pipeline();
  auto out = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_EQ(out->flags, uint64_t(VK_PIPELINE_CREATE_LIBRARY_BIT_KHR));  // micromap bit out
  EXPECT_TRUE(out->micromapsEnabled);
  // The stages use set 0.
  EXPECT_EQ(std::get<ommx::TableBinding>(out->backend), (ommx::TableBinding{1, 0}));
  // One supplied any-hit, after the application's five stages, named by both
  // triangle groups that had none; nothing else changes.
  ASSERT_EQ(out->stages.size(), 6u);
  EXPECT_EQ(out->suppliedAnyHits, 1u);
  EXPECT_TRUE(out->stages[5].supplied);
  EXPECT_EQ(out->stages[5].stage, VK_SHADER_STAGE_ANY_HIT_BIT_KHR);
  for (size_t i = 0; i < 5; ++i) EXPECT_EQ(out->stages[i].stage, in.stages[i].stage);
  ASSERT_EQ(out->groups.size(), in.groups.size());
  for (size_t g = 0; g < in.groups.size(); ++g) {
    EXPECT_EQ(out->groups[g].type, in.groups[g].type);
    EXPECT_EQ(out->groups[g].generalShader, in.groups[g].generalShader);
    EXPECT_EQ(out->groups[g].closestHitShader, in.groups[g].closestHitShader);
    EXPECT_EQ(out->groups[g].intersectionShader, in.groups[g].intersectionShader);
  }
  EXPECT_EQ(out->groups[2].anyHitShader, 3u);
  EXPECT_EQ(out->groups[3].anyHitShader, 5u);
  EXPECT_EQ(out->groups[4].anyHitShader, 5u);
  EXPECT_EQ(out->groups[5].anyHitShader, kUnused);  // procedural: the intersection prologue culls

  // Without the micromap flag, and skipping triangles: nothing supplied.
  in.flags = VK_PIPELINE_CREATE_RAY_TRACING_SKIP_TRIANGLES_BIT_KHR;
  auto skip = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(skip.ok()) << skip.message();
  EXPECT_FALSE(skip->micromapsEnabled);
  EXPECT_EQ(skip->suppliedAnyHits, 0u);
  EXPECT_EQ(skip->stages.size(), 5u);
}

TEST(RayTracingLowering, PipelineTableBinding) {
  RayTracingPipelineInput in = pipeline();
  in.stages[1].spirv = spirv().rmissSet2;
  auto out = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(out.ok()) << out.message();
  // One past the highest set of any stage.
  EXPECT_EQ(std::get<ommx::TableBinding>(out->backend).set, 3u);

  in.libraries = {{ommx::TableBinding{5, 2}, true}, {ommx::TableBinding{5, 2}, true}};
  auto linked = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(linked.ok()) << linked.message();
  EXPECT_EQ(std::get<ommx::TableBinding>(linked->backend), (ommx::TableBinding{5, 2}));

  in.libraries[1].backend = ommx::TableBinding{6, 2};
  auto mismatch = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(mismatch.ok());
  EXPECT_NE(mismatch.message().find("pLibraries[1]"), std::string::npos) << mismatch.message();

  in.libraries = {{ommx::TableBinding{5, 2}, false}};
  auto flag = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(flag.ok());
  EXPECT_NE(flag.message().find("OPACITY_MICROMAP"), std::string::npos) << flag.message();

  // An explicit binding the stages already use.
  in.libraries.clear();
  in.backend = ommx::TableBackend{2, 0};
  auto clash = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(clash.ok());
  EXPECT_NE(clash.message().find("stages[1] (miss)"), std::string::npos) << clash.message();
}

TEST(RayTracingLowering, PipelineRefusals) {
  RayTracingPipelineInput in = pipeline();
  in.flags |= kPipelineCreateRayTracingAllowMotion;
  auto motion = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(motion.ok());
  EXPECT_NE(motion.message().find("ALLOW_MOTION"), std::string::npos) << motion.message();

  in = pipeline();
  in.groups[2].anyHitShader = 9;
  auto range = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(range.ok());
  EXPECT_NE(range.message().find("groups[2].anyHitShader = 9"), std::string::npos)
      << range.message();

  in = pipeline();
  in.groups[3].closestHitShader = 1;  // the miss shader
  auto kind = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(kind.ok());
  EXPECT_NE(kind.message().find("groups[3].closestHitShader names stages[1] (miss)"),
            std::string::npos)
      << kind.message();
}

// lowerPipeline reads the barycentrics only in any-hit stages a triangle
// group names: an any-hit whose attribute cannot hold them (the
// intersection shader's struct) is accepted in a procedural group, refused
// once a triangle group names it too (the same module runs for triangles),
// and accepted again without the micromap flag or with triangles skipped.
TEST(RayTracingLowering, PipelineReadsBarycentricsOnlyForTriangleGroups) {
  const std::vector<uint32_t> custom = anyHitWith(
      "struct Hit { float t; vec3 normal; }; hitAttributeEXT Hit hit;", "hit.t + hit.normal.y");
  RayTracingPipelineInput in = pipeline();
  in.stages.push_back({VK_SHADER_STAGE_ANY_HIT_BIT_KHR, custom});
  in.groups[5].anyHitShader = 5;  // the procedural group
  auto procedural = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(procedural.ok()) << procedural.message();
  EXPECT_EQ(hitAttributeType(procedural->stages[5].spirv), hitAttributeType(custom));

  in.groups[2].anyHitShader = 5;  // and a triangle group
  auto both = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(both.ok());
  EXPECT_NE(both.message().find("stages[5] (any-hit): error: "), std::string::npos)
      << both.message();
  EXPECT_NE(both.message().find("does not begin with two 32-bit scalars"), std::string::npos)
      << both.message();

  for (uint64_t flags :
       {uint64_t(0), uint64_t(kPipelineCreateRayTracingOpacityMicromap |
                              VK_PIPELINE_CREATE_RAY_TRACING_SKIP_TRIANGLES_BIT_KHR)}) {
    in.flags = flags;
    auto accepted = rayTracingLowering().lowerPipeline(in);
    ASSERT_TRUE(accepted.ok()) << flags << ": " << accepted.message();
  }
}

// What the application passes to vkCreateRayTracingPipelinesKHR, read as is.
TEST(RayTracingLowering, InputFromCreateInfo) {
  const RayTracingPipelineInput app = pipeline();
  std::vector<VkPipelineShaderStageCreateInfo> stages(app.stages.size());
  std::vector<VkShaderModuleCreateInfo> modules(app.stages.size());
  for (size_t i = 0; i < stages.size(); ++i) {
    stages[i] = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    stages[i].stage = app.stages[i].stage;
    stages[i].pName = "main";
    if (i == 0) {
      // A module handle the callback resolves.
      stages[i].module = reinterpret_cast<VkShaderModule>(uintptr_t(0x1234));
    } else {
      // VK_KHR_maintenance5: the module's create info chained instead.
      modules[i] = {VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
      modules[i].codeSize = app.stages[i].spirv.size_bytes();
      modules[i].pCode = app.stages[i].spirv.data();
      stages[i].pNext = &modules[i];
    }
  }
  VkRayTracingPipelineCreateInfoKHR info{VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR};
  info.stageCount = uint32_t(stages.size());
  info.pStages = stages.data();
  info.groupCount = uint32_t(app.groups.size());
  info.pGroups = app.groups.data();
  // The micromap bit in VkPipelineCreateFlags2CreateInfoKHR, which replaces flags.
  struct {
    VkStructureType sType;
    const void* pNext;
    uint64_t flags;
  } flags2{VkStructureType(1000470005), nullptr, kPipelineCreateRayTracingOpacityMicromap};
  info.pNext = &flags2;
  info.flags = 0;
  VkPipeline libraryHandle = reinterpret_cast<VkPipeline>(uintptr_t(0x5678));
  VkPipelineLibraryCreateInfoKHR libraries{VK_STRUCTURE_TYPE_PIPELINE_LIBRARY_CREATE_INFO_KHR};
  libraries.libraryCount = 1;
  libraries.pLibraries = &libraryHandle;
  info.pLibraryInfo = &libraries;
  RayTracingCreateInfoSources sources;
  sources.spirvOf = [&](VkShaderModule m) {
    return m == stages[0].module ? app.stages[0].spirv : std::span<const uint32_t>();
  };
  const VkPipeline known = libraryHandle;
  sources.libraryOf = [known](VkPipeline p) -> std::optional<RayTracingPipelineInput::Library> {
    if (p == known) return RayTracingPipelineInput::Library{TableBinding{1, 0}, true};
    return std::nullopt;
  };
  auto in = rayTracingPipelineInput(info, sources);
  ASSERT_TRUE(in.ok()) << in.message();
  EXPECT_EQ(in->flags, kPipelineCreateRayTracingOpacityMicromap);
  ASSERT_EQ(in->stages.size(), app.stages.size());
  for (size_t i = 0; i < app.stages.size(); ++i) {
    EXPECT_EQ(in->stages[i].stage, app.stages[i].stage);
    EXPECT_EQ(in->stages[i].spirv.data(), app.stages[i].spirv.data());
  }
  EXPECT_EQ(in->groups.size(), app.groups.size());
  ASSERT_EQ(in->libraries.size(), 1u);
  auto out = rayTracingLowering().lowerPipeline(*in);
  ASSERT_TRUE(out.ok()) << out.message();
  EXPECT_TRUE(out->micromapsEnabled);

  libraryHandle = reinterpret_cast<VkPipeline>(uintptr_t(0x9999));  // unknown to libraryOf
  auto unknown = rayTracingPipelineInput(info, sources);
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.message().find("pLibraries[0]"), std::string::npos) << unknown.message();
  stages[2].pNext = nullptr;
  info.pLibraryInfo = nullptr;
  auto noCode = rayTracingPipelineInput(info, sources);
  ASSERT_FALSE(noCode.ok());
  EXPECT_NE(noCode.message().find("pStages[2]"), std::string::npos) << noCode.message();
}

// Callable shaders cannot trace and have no incoming flags: lowered only for
// the ray queries they hold, otherwise left as they are.
TEST(RayTracingLowering, CallableShadersPassThrough) {
  auto r = rayTracingLowering().lowerStage(compileStage(R"(#version 460
#extension GL_EXT_ray_tracing : require
layout(location = 0) callableDataInEXT uint data;
void main() { data += 1u; })",
                                                        "rcall"),
                                           atSet1());
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_FALSE(r->stats.tableBound);
  EXPECT_EQ(r->stats.traceRaySites + r->stats.incomingFlagReads + r->stats.anyHitPrologues, 0u);
}
