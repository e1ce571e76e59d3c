// The ray-tracing lowering in layer mode (a RegistryBackend as
// RayTracingStageOptions::backend) on the CPU: every stage kind validates, nothing is bound,
// the registry's address is baked in, custom-index reads give the
// application's value, and a pipeline refuses libraries of the other mode.
// What the lowered code computes is tests/gpu_rt_layer_mode_test.cpp's.
#include <gtest/gtest.h>

#include <spirv/unified1/spirv.h>

#include <map>
#include <set>

#include "ommx/passes/lower_ray_tracing.h"
#include "ray_tracing_stage_sources.h"

using namespace ommx;
using namespace ommx::test;

namespace {

constexpr uint64_t kRegistry = 0x0000001234567800ull;

RayTracingStageOptions layerMode() {
  RayTracingStageOptions o;
  o.backend = ommx::RegistryBackend{kRegistry};
  return o;
}

// A parsed view of a module's words, enough for the checks below.
struct Words {
  std::vector<uint32_t> w;
  template <typename F>
  void each(F f) const {
    for (size_t at = 5; at < w.size() && (w[at] >> 16); at += w[at] >> 16)
      f(w[at] & 0xFFFF, &w[at], w[at] >> 16);
  }
  uint32_t count(uint32_t opcode) const {
    uint32_t n = 0;
    each([&](uint32_t op, const uint32_t*, uint32_t) { n += op == opcode; });
    return n;
  }
  uint32_t decorations(uint32_t decoration) const {
    uint32_t n = 0;
    each([&](uint32_t op, const uint32_t* i, uint32_t) {
      n += op == SpvOpDecorate && i[2] == decoration;
    });
    return n;
  }
  uint32_t addressingModel() const {
    uint32_t m = ~0u;
    each([&](uint32_t op, const uint32_t* i, uint32_t) {
      if (op == SpvOpMemoryModel) m = i[1];
    });
    return m;
  }
  std::set<uint32_t> constantValues() const {
    std::set<uint32_t> out;
    each([&](uint32_t op, const uint32_t* i, uint32_t n) {
      if (op == SpvOpConstant && n == 4) out.insert(i[3]);
    });
    return out;
  }
  // The variable decorated BuiltIn `builtin`, 0 if none.
  uint32_t builtinVariable(uint32_t builtin) const {
    uint32_t v = 0;
    each([&](uint32_t op, const uint32_t* i, uint32_t n) {
      if (op == SpvOpDecorate && n == 4 && i[2] == SpvDecorationBuiltIn && i[3] == builtin)
        v = i[1];
    });
    return v;
  }
  // Results of OpLoad from `variable`.
  std::vector<uint32_t> loadsOf(uint32_t variable) const {
    std::vector<uint32_t> out;
    each([&](uint32_t op, const uint32_t* i, uint32_t) {
      if (op == SpvOpLoad && i[3] == variable) out.push_back(i[2]);
    });
    return out;
  }
  // The instruction defining `id` (opcode and operand words), for results
  // whose id is word 2.
  std::pair<uint32_t, std::vector<uint32_t>> definitionOf(uint32_t id) const {
    std::pair<uint32_t, std::vector<uint32_t>> out{0, {}};
    each([&](uint32_t op, const uint32_t* i, uint32_t n) {
      if (n > 2 && i[2] == id &&
          (op == SpvOpLoad || op == SpvOpBitcast || op == SpvOpCopyObject ||
           op == SpvOpFunctionCall))
        out = {op, std::vector<uint32_t>(i, i + n)};
    });
    return out;
  }
};

}  // namespace

// Each stage kind validates (lowerStage runs spirv-val), binds nothing, and
// where it links helpers bakes the registry's words and addresses
// PhysicalStorageBuffer64.
TEST(RayTracingLayerMode, EachStageValidatesWithoutADescriptor) {
  struct Case {
    const char* file;
    uint32_t anyHit, intersection, customIndex;
    bool helpers;
  } cases[] = {{"rt/omm_pipeline.rgen", 0, 0, 0, false},
               {"rt/omm_pipeline.rmiss", 0, 0, 0, false},
               {"rt/omm_pipeline.rchit", 0, 0, 1, true},  // reads gl_InstanceCustomIndexEXT
               {"rt/omm_pipeline.rahit", 1, 0, 0, true},
               {"rt/omm_pipeline.rint", 0, 1, 0, true}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    const Words in{compileStageFile(c.file)};
    auto r = rayTracingLowering().lowerStage(in.w, layerMode());
    ASSERT_TRUE(r.ok()) << r.message();
    const Words out{r->spirv};
    EXPECT_TRUE(std::holds_alternative<ommx::RegistryBackend>(r->stats.backend));
    EXPECT_FALSE(r->stats.tableBound);
    EXPECT_EQ(r->stats.anyHitPrologues, c.anyHit);
    EXPECT_EQ(r->stats.intersectionPrologues, c.intersection);
    EXPECT_EQ(r->stats.customIndexReads, c.customIndex);
    EXPECT_EQ(r->stats.hitIndexReads, 0u) << "the layer never partitions geometry";
    EXPECT_EQ(out.decorations(SpvDecorationDescriptorSet),
              in.decorations(SpvDecorationDescriptorSet));
    EXPECT_EQ(out.decorations(SpvDecorationBinding), in.decorations(SpvDecorationBinding));
    const auto values = out.constantValues();
    if (c.helpers) {
      EXPECT_EQ(out.addressingModel(), uint32_t(SpvAddressingModelPhysicalStorageBuffer64));
      EXPECT_TRUE(values.count(uint32_t(kRegistry))) << "registry address low word";
      EXPECT_TRUE(values.count(uint32_t(kRegistry >> 32))) << "registry address high word";
    } else {
      EXPECT_EQ(out.addressingModel(), in.addressingModel());
    }
  }
  // The table mode of the same closest-hit remaps geometry and primitive, not
  // the custom index: the two modes really differ.
  RayTracingStageOptions table;
  table.backend = ommx::TableBackend{.set = 1};
  auto t = rayTracingLowering().lowerStage(compileStageFile("rt/omm_pipeline.rchit"), table);
  ASSERT_TRUE(t.ok()) << t.message();
  EXPECT_EQ(t->stats.customIndexReads, 0u);
  EXPECT_EQ(t->stats.hitIndexReads, 2u);
  EXPECT_TRUE(t->stats.tableBound);
}

// The application's read of gl_InstanceCustomIndexEXT keeps its result id,
// which is now the helper's answer: the only load of the builtin feeds the
// call.
TEST(RayTracingLayerMode, CustomIndexReadsReturnTheApplicationsValue) {
  for (const char* stage : {"rchit", "rahit", "rint"}) {
    SCOPED_TRACE(stage);
    const std::string source =
        std::string(R"(#version 460
#extension GL_EXT_ray_tracing : require
layout(set = 0, binding = 0, std430) buffer Out { uint v[]; };
)") + (std::string(stage) == "rint" ? "" : "hitAttributeEXT vec2 bary;\n") +
        R"(void main() { v[gl_LaunchIDEXT.x] = uint(gl_InstanceCustomIndexEXT); })";
    const Words in{compileStage(source, stage)};
    const uint32_t var = in.builtinVariable(SpvBuiltInInstanceCustomIndexKHR);
    ASSERT_NE(var, 0u);
    const auto appLoads = in.loadsOf(var);
    ASSERT_EQ(appLoads.size(), 1u);
    auto r = rayTracingLowering().lowerStage(in.w, layerMode());
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r->stats.customIndexReads, 1u);
    const Words out{r->spirv};
    // Follow the application's result back: copies and casts of a call.
    uint32_t id = appLoads[0];
    auto def = out.definitionOf(id);
    while (def.first == SpvOpBitcast || def.first == SpvOpCopyObject) {
      id = def.second[3];
      def = out.definitionOf(id);
    }
    EXPECT_EQ(def.first, uint32_t(SpvOpFunctionCall))
        << "the application's custom index is still the driver's (opcode " << def.first << ")";
  }
}

// Ray queries inside a ray-tracing stage are lowered in layer mode too.
TEST(RayTracingLayerMode, RayQueriesInsideStagesUseTheRegistry) {
  const Words in{compileStage(R"(#version 460
#extension GL_EXT_ray_tracing : require
#extension GL_EXT_ray_query : require
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(set = 0, binding = 1, std430) buffer Out { uint v[]; };
void main() {
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, gl_RayFlagsOpaqueEXT, 0xFF, vec3(0), 0.0, vec3(0, 0, 1), 9.0);
  while (rayQueryProceedEXT(q)) {}
  v[0] = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true));
})",
                              "rgen")};
  auto r = rayTracingLowering().lowerStage(in.w, layerMode());
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_TRUE(std::holds_alternative<ommx::RegistryBackend>(r->stats.rayQueries.backend));
  EXPECT_FALSE(r->stats.rayQueries.tableBound);
  EXPECT_EQ(r->stats.rayQueries.customIndexSites, 1u);
  EXPECT_GE(r->stats.rayQueries.initializeSites, 1u);
  const Words out{r->spirv};
  EXPECT_EQ(out.decorations(SpvDecorationDescriptorSet),
            in.decorations(SpvDecorationDescriptorSet));
  EXPECT_EQ(out.addressingModel(), uint32_t(SpvAddressingModelPhysicalStorageBuffer64));
}

TEST(RayTracingLayerMode, BadOptionsAreRefused) {
  const auto rchit = compileStageFile("rt/omm_pipeline.rchit");
  RayTracingStageOptions o = layerMode();
  o.backend = ommx::RegistryBackend{0};
  auto zero = rayTracingLowering().lowerStage(rchit, o);
  ASSERT_FALSE(zero.ok());
  EXPECT_NE(
      zero.message().find(
          "RayTracingStageOptions::backend: RegistryBackend::address 0 is not a device address"),
      std::string::npos)
      << zero.message();
  o.backend = ommx::RegistryBackend{kRegistry + 4};
  auto odd = rayTracingLowering().lowerStage(rchit, o);
  ASSERT_FALSE(odd.ok());
  EXPECT_NE(odd.message().find("0x1234567804 is not 8-byte aligned"), std::string::npos)
      << odd.message();
}

namespace {

VkRayTracingShaderGroupCreateInfoKHR group(VkRayTracingShaderGroupTypeKHR type, uint32_t general,
                                           uint32_t closest, uint32_t any, uint32_t isec) {
  VkRayTracingShaderGroupCreateInfoKHR g{};
  g.sType = VK_STRUCTURE_TYPE_RAY_TRACING_SHADER_GROUP_CREATE_INFO_KHR;
  g.type = type;
  g.generalShader = general;
  g.closestHitShader = closest;
  g.anyHitShader = any;
  g.intersectionShader = isec;
  return g;
}
constexpr uint32_t kUnused = VK_SHADER_UNUSED_KHR;

struct Spirv {
  std::vector<uint32_t> rgen = compileStageFile("rt/omm_pipeline.rgen");
  std::vector<uint32_t> rmiss = compileStageFile("rt/omm_pipeline.rmiss");
  std::vector<uint32_t> rchit = compileStageFile("rt/omm_pipeline.rchit");
  std::vector<uint32_t> rahit = compileStageFile("rt/omm_pipeline.rahit");
  std::vector<uint32_t> rint = compileStageFile("rt/omm_pipeline.rint");
};

const Spirv& spirv() {
  static Spirv s;
  return s;
}

RayTracingPipelineInput pipeline() {
  RayTracingPipelineInput in;
  in.flags = kPipelineCreateRayTracingOpacityMicromap;
  in.backend = ommx::RegistryBackend{kRegistry};
  in.stages = {{VK_SHADER_STAGE_RAYGEN_BIT_KHR, spirv().rgen},
               {VK_SHADER_STAGE_MISS_BIT_KHR, spirv().rmiss},
               {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, spirv().rchit},
               {VK_SHADER_STAGE_ANY_HIT_BIT_KHR, spirv().rahit},
               {VK_SHADER_STAGE_INTERSECTION_BIT_KHR, spirv().rint}};
  in.groups = {
      group(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, kUnused, kUnused, kUnused),
      group(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, kUnused, kUnused, kUnused),
      group(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, 2, 3, kUnused),
      group(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, 2, kUnused, kUnused),
      group(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, kUnused, 2, kUnused, 4)};
  return in;
}

}  // namespace

// Same shape as table mode (stages in order, then the supplied any-hit;
// groups unchanged in count and order), no table binding, every stage and
// the supplied any-hit in layer mode.
TEST(RayTracingLayerMode, PipelineKeepsItsShapeAndBindsNothing) {
  const RayTracingPipelineInput in = pipeline();
  auto out = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(out.ok()) << out.message();
  ASSERT_TRUE(std::holds_alternative<ommx::RegistryBackend>(out->backend));
  EXPECT_EQ(std::get<ommx::RegistryBackend>(out->backend).address, kRegistry);
  EXPECT_EQ(out->flags, 0u);
  ASSERT_EQ(out->stages.size(), 6u);
  EXPECT_EQ(out->suppliedAnyHits, 1u);
  EXPECT_TRUE(out->stages[5].supplied);
  for (size_t i = 0; i < 5; ++i) EXPECT_EQ(out->stages[i].stage, in.stages[i].stage);
  ASSERT_EQ(out->groups.size(), in.groups.size());
  EXPECT_EQ(out->groups[2].anyHitShader, 3u);
  EXPECT_EQ(out->groups[3].anyHitShader, 5u);
  EXPECT_EQ(out->groups[4].anyHitShader, kUnused);
  for (size_t i = 0; i < out->stages.size(); ++i) {
    SCOPED_TRACE(i);
    const Words w{out->stages[i].spirv};
    const uint32_t inputSets =
        i < in.stages.size()
            ? Words{std::vector<uint32_t>(in.stages[i].spirv.begin(), in.stages[i].spirv.end())}
                  .decorations(SpvDecorationDescriptorSet)
            : 0u;
    EXPECT_EQ(w.decorations(SpvDecorationDescriptorSet), inputSets);
  }
  // The supplied any-hit classifies through the registry.
  const Words supplied{out->stages[5].spirv};
  EXPECT_EQ(supplied.addressingModel(), uint32_t(SpvAddressingModelPhysicalStorageBuffer64));
  EXPECT_TRUE(supplied.constantValues().count(uint32_t(kRegistry)));
}

TEST(RayTracingLayerMode, PipelineRefusesMixingModes) {
  RayTracingPipelineInput in = pipeline();
  RayTracingPipelineInput::Library layerLibrary;
  layerLibrary.backend = ommx::RegistryBackend{kRegistry};
  in.libraries = {layerLibrary, layerLibrary};
  auto linked = rayTracingLowering().lowerPipeline(in);
  ASSERT_TRUE(linked.ok()) << linked.message();

  in.libraries[1] = RayTracingPipelineInput::Library{};  // a table-mode library
  auto tableLibrary = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(tableLibrary.ok());
  EXPECT_NE(tableLibrary.message().find("pLibraries[1] was lowered in table mode but the pipeline "
                                        "linking it is in layer mode (RegistryBackend address "
                                        "0x1234567800)"),
            std::string::npos)
      << tableLibrary.message();

  in.libraries[1].backend = ommx::RegistryBackend{kRegistry + 8};  // another device's registry
  auto other = rayTracingLowering().lowerPipeline(in);
  ASSERT_FALSE(other.ok());
  EXPECT_NE(other.message().find("pLibraries[1] was lowered in layer mode (RegistryBackend address "
                                 "0x1234567808)"),
            std::string::npos)
      << other.message();

  RayTracingPipelineInput table = pipeline();
  table.backend = ommx::TableBackend{};
  table.libraries = {layerLibrary};
  auto layerIntoTable = rayTracingLowering().lowerPipeline(table);
  ASSERT_FALSE(layerIntoTable.ok());
  EXPECT_NE(layerIntoTable.message().find("pLibraries[0] was lowered in layer mode"),
            std::string::npos)
      << layerIntoTable.message();
  EXPECT_NE(layerIntoTable.message().find("is in table mode"), std::string::npos)
      << layerIntoTable.message();
}
