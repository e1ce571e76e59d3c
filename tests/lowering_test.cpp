// The lowering pass on the CPU: every stage, what must not survive, the
// refusals, malformed input, and thread safety.
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <spirv/unified1/spirv.h>

#include "kOmmShapeWrapperFunctionSpv.h"
#include "ommx/constants.h"
#include "ommx/glslc/glsl_frontend.h"
#include "ommx/passes/lower_ray_queries.h"
#include "support/spirv_check.h"
#include "test_shaders.h"

using namespace ommx;
using ommx::test::compileShaderFile;
using ommx::test::disassemble;
using ommx::test::instructionsOf;
using ommx::test::spirvMatches;

namespace {

// A 32-bit integer constant's value, from its disassembled operand.
std::optional<uint64_t> integerValue(const std::string& token) {
  if (token.empty() || token.find_first_not_of("-0123456789") != std::string::npos)
    return std::nullopt;
  return uint64_t(std::stoll(token));
}

// Everything of the extension the output must not contain. (Capability
// 6032 and OpacityMicromapIdKHR, which the packaged disassembler does not
// know, fail the disassembly.)
void expectNoTraceOfTheExtension(const std::vector<uint32_t>& w) {
  EXPECT_TRUE(spirvMatches(w, R"(
; CHECK-NOT: OpCapability RayTracingOpacityMicromapEXT
; CHECK-NOT: opacity_micromap
; CHECK-NOT: OpacityMicromap
)"));
  const std::string text = disassemble(w);
  std::set<std::string> constantsWith0x400;
  for (const auto& c : instructionsOf(text, "OpConstant"))
    if (auto v = c.size() == 5 ? integerValue(c[4]) : std::nullopt; v && (*v & 0x400u))
      constantsWith0x400.insert(c[0]);
  for (const auto& init : instructionsOf(text, "OpRayQueryInitializeKHR")) {
    ASSERT_GE(init.size(), 4u);
    EXPECT_FALSE(constantsWith0x400.count(init[3]))
        << "flag 0x400 reaches OpRayQueryInitializeKHR: " << init[3];
  }
}

Result<LoweringResult> lower(const std::vector<uint32_t>& spirv, LoweringOptions o = {}) {
  return lowerOpacityMicromaps(spirv, o);
}

}  // namespace

TEST(Lowering, EveryRayQueryStageLowersAndValidates) {
  for (const char* file :
       {"stages/omm_stage.vert", "stages/omm_stage.frag", "stages/omm_stage.rgen",
        "stages/omm_stage.rchit", "stages/omm_stage.rmiss", "omm_shape.comp",
        "omm_shape_structured.comp", "omm_shape_khr_spec.comp"}) {
    for (TargetEnv env : {TargetEnv::kVulkan1_2, TargetEnv::kVulkan1_3}) {
      SCOPED_TRACE(file);
      const auto input = compileShaderFile(file, env);
      LoweringOptions o;
      o.validation.targetEnv = env;  // validation is on by default
      auto r = lower(input, o);
      ASSERT_TRUE(r.ok()) << r.message();
      EXPECT_GT(r->stats.proceedSites, 0u);
      EXPECT_GT(r->stats.initializeSites, 0u);
      expectNoTraceOfTheExtension(r->spirv);
    }
  }
}

// The helpers keep the last candidate's records in Private variables whose
// zero value means "nothing cached". glslang initializes globals in main(),
// which the pass does not import, and an uninitialized Private variable is
// undefined (lavapipe happens to zero it, so the GPU tests would not notice):
// every Private variable the pass adds must carry a null initializer, but for
// the ray-flag shadow it gives each ray query (written by every
// rayQueryInitializeEXT before any read), in both backends.
TEST(Lowering, HelperCachesGetNullInitializers) {
  struct Privates {
    std::set<std::string> all, nullInitialized;
    size_t rayQueries = 0;
  };
  // By id number (no friendly names), so the input's and the output's compare.
  auto privates = [](const std::vector<uint32_t>& w) {
    Privates p;
    const std::string text = disassemble(w, false);
    std::set<std::string> nulls, rayQueryTypes, rayQueryPointers;
    for (const auto& n : instructionsOf(text, "OpConstantNull")) nulls.insert(n[0]);
    for (const auto& t : instructionsOf(text, "OpTypeRayQueryKHR")) rayQueryTypes.insert(t[0]);
    for (const auto& t : instructionsOf(text, "OpTypePointer"))
      if (rayQueryTypes.count(t[4])) rayQueryPointers.insert(t[0]);
    // %v = OpVariable %type Private [%initializer]
    for (const auto& v : instructionsOf(text, "OpVariable")) {
      if (v[4] != "Private") continue;
      p.all.insert(v[0]);
      p.rayQueries += rayQueryPointers.count(v[3]);
      if (v.size() == 6 && nulls.count(v[5])) p.nullInitialized.insert(v[0]);
    }
    return p;
  };
  for (bool layer : {false, true}) {
    SCOPED_TRACE(layer ? "layer mode" : "table mode");
    const auto input = compileShaderFile("omm_shape.comp", TargetEnv::kVulkan1_3);
    LoweringOptions o;
    o.validation.targetEnv =
        TargetEnv::kVulkan1_3;  // SPIR-V 1.6: interfaces list Private variables
    if (layer) o.backend = ommx::RegistryBackend{0x10000ull};
    auto r = lower(input, o);  // validates, interfaces included
    ASSERT_TRUE(r.ok()) << r.message();
    const Privates in = privates(input), out = privates(r->spirv);
    ASSERT_GT(in.rayQueries, 0u);
    size_t added = 0, nullInitialized = 0;
    for (const std::string& v : out.all)
      if (!in.all.count(v)) ++added, nullInitialized += out.nullInitialized.count(v);
    EXPECT_GT(nullInitialized, 0u) << "no helper cache with a null initializer";
    EXPECT_EQ(added - nullInitialized, in.rayQueries)
        << "Private variables added without a null initializer, beyond one shadow a ray query";
  }
}

TEST(Lowering, KhrSpecConstantKeepsItsSpecId) {
  auto r = lower(compileShaderFile("omm_shape_khr_spec.comp"));
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.semantics, MicromapSemantics::kKhr);
  // gl_EnableOpacityMicromapEXT keeps its SpecId 7.
  EXPECT_TRUE(spirvMatches(r->spirv, R"(; CHECK: OpDecorate {{%\w+}} SpecId 7)"));
}

// Which proceeds the pass filters in the application's own loop: exactly
// those that are a loop's condition with nothing in the loop's continue
// block; every other shape keeps the nested filtering loop. Both validate.
TEST(Lowering, ProceedAsTheLoopConditionIsFilteredInTheApplicationsLoop) {
  const std::string head = R"(#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
layout(local_size_x = 1) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(set = 0, binding = 1, std430) buffer Out { uint result[]; };
void main() {
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, result[0], 0xFF, vec3(0), 0.0, vec3(0, 0, -1), 1.0);
  uint n = 0u;
)";
  struct Shape {
    const char* loop;
    uint32_t fused;
  } shapes[] = {
      {"while (rayQueryProceedEXT(q)) ++n;", 1},
      {"while (rayQueryProceedEXT(q)) { if (n > 3u) break; ++n; }", 1},
      {"while (rayQueryProceedEXT(q)) { if (n == 2u) { ++n; continue; } n += 2u; }", 1},
      {"for (uint k = 0u; rayQueryProceedEXT(q); ++k) n = k;", 0},  // continue block has ++k
      {"for (;;) { if (!rayQueryProceedEXT(q)) break; ++n; }", 0},
      {"do { ++n; } while (rayQueryProceedEXT(q));", 0},
      {"bool more = rayQueryProceedEXT(q); if (more) n = 1u;", 0},
      {"while (rayQueryProceedEXT(q)) { while (rayQueryProceedEXT(q)) ++n; }", 2},
      // The condition stores before it proceeds: that must not repeat per skipped candidate.
      {"while ((result[2] = n, rayQueryProceedEXT(q))) ++n;", 0},
  };
  for (const Shape& shape : shapes) {
    SCOPED_TRACE(shape.loop);
    GlslCompileOptions o;
    o.fileName = "loop_shape.comp";
    auto compiled = compileGlsl(head + "  " + shape.loop + "\n  result[1] = n;\n}\n", o);
    ASSERT_TRUE(compiled.ok()) << compiled.message();
    LoweringOptions layer;
    layer.backend = ommx::RegistryBackend{0x10000};
    for (const LoweringOptions& options : {LoweringOptions{}, layer}) {
      auto r = lower(compiled->spirv, options);  // validates
      ASSERT_TRUE(r.ok()) << r.message();
      EXPECT_EQ(r->stats.fusedProceedSites, shape.fused);
      EXPECT_GE(r->stats.proceedSites, r->stats.fusedProceedSites);
      EXPECT_GE(r->stats.proceedSites, 1u);
    }
  }
}

TEST(Lowering, SendsAnyHitShadersToTheRayTracingLowering) {
  const auto input = compileShaderFile("stages/anyhit.rahit");
  auto r = lower(input);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("error: word "), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("OpEntryPoint"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("needs the ray-tracing lowering"), std::string::npos) << r.message();
}

TEST(Lowering, RefusesTraceRayWithForce2State) {
  auto r = lower(compileShaderFile("stages/trace_2state.rgen"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("OpTraceRayKHR"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("0x400"), std::string::npos) << r.message();
}

TEST(Lowering, TableBindingDefaultsAndCollisions) {
  const auto input = compileShaderFile("omm_shape.comp");  // uses set 0, bindings 0..2
  auto r = lower(input);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(std::get<ommx::TableBinding>(r->stats.backend), (ommx::TableBinding{1, 0}));
  LoweringOptions o;
  o.backend = ommx::TableBackend{0, 2};
  auto clash = lower(input, o);
  ASSERT_FALSE(clash.ok());
  EXPECT_NE(clash.message().find("descriptor set 0 binding 2 is already used"), std::string::npos)
      << clash.message();
  o.backend = ommx::TableBackend{0, 3};
  auto ok = lower(input, o);
  ASSERT_TRUE(ok.ok()) << ok.message();
  EXPECT_EQ(std::get<ommx::TableBinding>(ok->stats.backend), (ommx::TableBinding{0, 3}));
}

TEST(Lowering, ModuleWithoutRayQueriesOrExtensionIsUnchanged) {
  // A plain compute shader: nothing to do, nothing added.
  const std::string src =
      "#version 460\nlayout(local_size_x=1) in; layout(set=0,binding=0) buffer B { uint x; };\n"
      "void main() { x = 1u; }\n";
  GlslCompileOptions co;
  co.fileName = "plain.comp";
  auto compiled = compileGlsl(src, co);
  ASSERT_TRUE(compiled.ok()) << compiled.message();
  auto r = lower(compiled->spirv);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->spirv, compiled->spirv);
  EXPECT_FALSE(r->stats.tableBound);
}

TEST(Lowering, IsThreadSafe) {
  const auto input = compileShaderFile("omm_shape_structured.comp");
  RayQueryLowering lowering;
  auto reference = lowering.run(input);
  ASSERT_TRUE(reference.ok()) << reference.message();
  std::vector<std::thread> threads;
  std::atomic<int> differing{0};
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&] {
      for (int i = 0; i < 20; ++i) {
        auto r = lowering.run(input);
        if (!r.ok() || r->spirv != reference->spirv) ++differing;
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(differing.load(), 0);
}

// ---- Malformed input ---------------------------------------------------

namespace {

struct Malformation {
  const char* name;
  std::function<void(std::vector<uint32_t>&)> mutate;
  const char* expected;  // a fragment of the error
};

// Word offset of the first instruction with `opcode`.
size_t find(const std::vector<uint32_t>& w, uint32_t opcode) {
  for (size_t at = 5; at < w.size(); at += std::max(1u, w[at] >> 16))
    if ((w[at] & 0xFFFF) == opcode) return at;
  return 0;
}

}  // namespace

TEST(Lowering, MalformedModulesGetPreciseErrors) {
  const auto valid = compileShaderFile("omm_shape.comp");
  ASSERT_FALSE(valid.empty());
  const std::vector<Malformation> corpus = {
      {"empty", [](auto& w) { w.clear(); }, "module is truncated: 0 words"},
      {"header only part", [](auto& w) { w.resize(3); }, "module is truncated: 3 words"},
      {"bad magic", [](auto& w) { w[0] = 0xDEADBEEF; }, "word 0: bad magic number 0xdeadbeef"},
      {"big endian", [](auto& w) { w[0] = 0x03022307; }, "big-endian"},
      {"zero bound", [](auto& w) { w[3] = 0; }, "id bound 0"},
      {"word count past the end", [](auto& w) { w.back() = (w.back() & 0xFFFFu) | 5u << 16; },
       "word count 5 runs past the end"},
      {"missing OpFunctionEnd", [](auto& w) { w.resize(w.size() - 1); }, "has no OpFunctionEnd"},
      {"word count zero", [](auto& w) { w[5] &= 0xFFFFu; },
       "word 5 (OpCapability): word count is 0"},
      // An unknown opcode is carried through unless it may use what the pass
      // rewrites (tests/spirv_compat_test.cpp): here, the ray query.
      {"unknown opcode on a ray query",
       [](auto& w) {
         const size_t at = find(w, 4473);  // OpRayQueryInitializeKHR
         w[at] = (w[at] & 0xFFFF0000u) | 0x7FFF;
       },
       "(Op<32767>, of a layout"},
      {"id out of bound",
       [](auto& w) {
         const size_t at = find(w, 4473);  // OpRayQueryInitializeKHR
         w[at + 1] = w[3] + 5;
       },
       "is out of bounds"},
      {"bound too small", [](auto& w) { w[3] = 10; }, "is out of bounds (bound 10)"},
      {"mode operand not a bool",
       [](auto& w) {
         // Append OpExecutionModeId %main OpacityMicromapIdKHR %<a uint constant>.
         const size_t ep = find(w, 15);  // OpEntryPoint
         const size_t c = find(w, 43);   // OpConstant
         const size_t em = find(w, 16);  // OpExecutionMode: insert before it
         w.insert(w.begin() + em, {4u << 16 | 331u, w[ep + 2], 6031u, w[c + 2]});
       },
       "OpExecutionModeId"},
  };
  LoweringOptions layer;
  layer.backend = ommx::RegistryBackend{0x7f0000001000ull};
  for (const LoweringOptions& options : {LoweringOptions{}, layer})
    for (const Malformation& m : corpus) {
      SCOPED_TRACE(ommx::registryAddressOf(options.backend) ? "layer mode" : "table mode");
      auto w = valid;
      m.mutate(w);
      auto r = lower(w, options);
      ASSERT_FALSE(r.ok()) << m.name;
      EXPECT_NE(r.message().find(m.expected), std::string::npos) << m.name << ": " << r.message();
      EXPECT_EQ(r.message().rfind("error: ", 0), 0u) << m.name << ": " << r.message();
    }
}

// A bounded in-process fuzz run (the libFuzzer target in passes/fuzz does the
// same coverage-guided): random corruptions of valid modules must give either
// a lowered module or an error, never a crash or a hang.
TEST(Lowering, SurvivesRandomCorruption) {
  const auto valid = compileShaderFile("omm_shape_structured.comp");
  const auto khr = compileShaderFile("omm_shape_khr_spec.comp");
  RayQueryLowering lowering;
  std::mt19937 rng(99);
  int errors = 0, lowered = 0;
  for (int i = 0; i < 3000; ++i) {
    auto w = (i % 2) ? valid : khr;
    const int edits = 1 + int(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = rng() % w.size();
      switch (rng() % 5) {
        case 0:
          w[at] ^= 1u << (rng() % 32);
          break;
        case 1:
          w[at] = rng();
          break;
        case 2:
          w.resize(at);
          break;
        case 3:
          w.insert(w.begin() + at, rng());
          break;
        default:
          w[at] = (w[at] & 0xFFFF0000u) | (rng() % 6100);
          break;
      }
      if (w.empty()) break;
    }
    auto r = lowering.run(w);
    (r.ok() ? lowered : errors)++;
    if (!r.ok()) {
      ASSERT_EQ(r.message().rfind("error: ", 0), 0u) << r.message();
    }
  }
  EXPECT_GT(errors, 1000);
}

TEST(Lowering, LayerModeSurvivesRandomCorruption) {
  const auto valid = compileShaderFile("omm_shape_structured.comp");
  RayQueryLowering lowering;
  LoweringOptions o;
  o.backend = ommx::RegistryBackend{0x123400000100ull};
  std::mt19937 rng(7);
  int errors = 0;
  for (int i = 0; i < 1000; ++i) {
    auto w = valid;
    for (int e = 0; e < 1 + int(rng() % 3); ++e) {
      const size_t at = rng() % w.size();
      w[at] = (rng() % 2) ? rng() : (w[at] ^ (1u << (rng() % 32)));
    }
    auto r = lowering.run(w, o);
    if (!r.ok()) {
      ++errors;
      ASSERT_EQ(r.message().rfind("error: ", 0), 0u) << r.message();
    }
  }
  EXPECT_GT(errors, 100);
}

// ---- Layer mode ----------------------------------------------------------

namespace {

constexpr uint64_t kRegistry = 0x0000123487654300ull;  // both words non-zero, 8-aligned

// What the layer-mode tests compare, from the disassembly by id number.
struct Summary {
  std::string addressing;
  std::set<std::string> capabilities;
  std::set<std::string> extensions;
  uint32_t descriptorSets = 0;                   // OpDecorate ... DescriptorSet
  std::set<std::string> specIds;                 // OpDecorate ... SpecId n
  std::set<uint64_t> uintConstants;              // values of 32-bit integer OpConstants
  std::map<std::string, std::string> definedBy;  // result id -> opcode
};

// `w` without the KHR opacity micromap declarations the packaged
// disassembler does not know (capability 6032, OpacityMicromapIdKHR): an
// input's summary.
std::vector<uint32_t> withoutUnknownDeclarations(const std::vector<uint32_t>& w) {
  std::vector<uint32_t> out(w.begin(), w.begin() + std::min<size_t>(w.size(), 5));
  for (size_t at = 5; at < w.size() && (w[at] >> 16); at += w[at] >> 16) {
    const uint32_t op = w[at] & 0xFFFFu, count = w[at] >> 16;
    if (op == SpvOpCapability && w[at + 1] == OMMX_SPV_CAPABILITY_OPACITY_MICROMAP_EXECUTION_MODE)
      continue;
    if (op == SpvOpExecutionModeId && count > 2 &&
        w[at + 2] == OMMX_SPV_EXECUTION_MODE_OPACITY_MICROMAP_ID)
      continue;
    out.insert(out.end(), w.begin() + at, w.begin() + at + count);
  }
  return out;
}

Summary summarize(const std::vector<uint32_t>& module) {
  Summary s;
  const std::string text = disassemble(withoutUnknownDeclarations(module), false);
  EXPECT_EQ(text.rfind("<disassembly failed", 0), std::string::npos) << text;
  for (const auto& c : instructionsOf(text, "OpCapability")) s.capabilities.insert(c[1]);
  for (const auto& e : instructionsOf(text, "OpExtension")) s.extensions.insert(e[1]);
  for (const auto& m : instructionsOf(text, "OpMemoryModel")) s.addressing = m[1];
  for (const auto& d : instructionsOf(text, "OpDecorate")) {
    if (d[2] == "DescriptorSet") ++s.descriptorSets;
    if (d[2] == "SpecId") s.specIds.insert(d[3]);
  }
  for (const auto& c : instructionsOf(text, "OpConstant"))
    if (auto v = c.size() == 5 ? integerValue(c[4]) : std::nullopt) s.uintConstants.insert(*v);
  for (const char* op :
       {"OpFunctionCall", "OpBitcast", "OpRayQueryGetIntersectionInstanceCustomIndexKHR",
        "OpRayQueryGetIntersectionGeometryIndexKHR"})
    for (const auto& inst : instructionsOf(text, op)) s.definedBy[inst[0]] = op;
  return s;
}

constexpr const char* kOpCustomIndex = "OpRayQueryGetIntersectionInstanceCustomIndexKHR";
constexpr const char* kOpGeometryIndex = "OpRayQueryGetIntersectionGeometryIndexKHR";

std::vector<std::string> resultsOf(const std::vector<uint32_t>& w, const char* opcode) {
  std::vector<std::string> out;
  for (const auto& inst : instructionsOf(disassemble(w, false), opcode)) out.push_back(inst[0]);
  return out;
}

std::vector<uint32_t> compileSource(const std::string& source, const char* name) {
  GlslCompileOptions o;
  o.fileName = name;
  o.includeDirs = {OMMX_GLSL_DIR};
  auto r = compileGlsl(source, o);
  EXPECT_TRUE(r.ok()) << r.message();
  return r.ok() ? r->spirv : std::vector<uint32_t>{};
}

}  // namespace

TEST(LayerMode, EveryRayQueryStageValidatesWithoutADescriptor) {
  for (const char* file :
       {"stages/omm_stage.vert", "stages/omm_stage.frag", "stages/omm_stage.rgen",
        "stages/omm_stage.rchit", "stages/omm_stage.rmiss", "omm_shape.comp",
        "omm_shape_structured.comp", "omm_shape_khr_spec.comp", "registry_shape.comp"}) {
    for (TargetEnv env : {TargetEnv::kVulkan1_2, TargetEnv::kVulkan1_3}) {
      SCOPED_TRACE(file);
      const auto input = compileShaderFile(file, env);
      LoweringOptions o;
      o.validation.targetEnv = env;
      o.backend = ommx::RegistryBackend{kRegistry};
      auto r = lower(input, o);  // validates
      ASSERT_TRUE(r.ok()) << r.message();
      EXPECT_TRUE(std::holds_alternative<ommx::RegistryBackend>(r->stats.backend));
      EXPECT_FALSE(r->stats.tableBound);
      expectNoTraceOfTheExtension(r->spirv);
      const Summary in = summarize(input), out = summarize(r->spirv);
      EXPECT_EQ(out.descriptorSets, in.descriptorSets) << "a descriptor was added";
      EXPECT_EQ(out.addressing, "PhysicalStorageBuffer64");
      EXPECT_TRUE(out.capabilities.count("PhysicalStorageBufferAddresses"));
      EXPECT_FALSE(out.capabilities.count("Int64")) << "Int64 is not needed";
      // The address is baked in as constants, not left to specialization.
      EXPECT_TRUE(out.uintConstants.count(uint32_t(kRegistry)));
      EXPECT_TRUE(out.uintConstants.count(uint32_t(kRegistry >> 32)));
      EXPECT_EQ(out.specIds, in.specIds);
    }
  }
}

TEST(LayerMode, CustomIndexReadsAreTheApplicationsOnlyInLayerMode) {
  const auto input = compileShaderFile("registry_shape.comp");
  const std::vector<std::string> reads = resultsOf(input, kOpCustomIndex);
  ASSERT_EQ(reads.size(), 2u);  // candidate and committed
  LoweringOptions layer;
  layer.backend = ommx::RegistryBackend{kRegistry};
  auto l = lower(input, layer);
  ASSERT_TRUE(l.ok()) << l.message();
  EXPECT_EQ(l->stats.customIndexSites, 2u);
  const Summary ls = summarize(l->spirv);
  for (const std::string& id : reads) {
    ASSERT_TRUE(ls.definedBy.count(id)) << id;
    EXPECT_TRUE(ls.definedBy.at(id) == "OpFunctionCall" || ls.definedBy.at(id) == "OpBitcast")
        << id << " is still the driver's read (" << ls.definedBy.at(id) << ")";
  }
  auto t = lower(input);
  ASSERT_TRUE(t.ok()) << t.message();
  EXPECT_EQ(t->stats.customIndexSites, 0u);
  const Summary ts = summarize(t->spirv);
  for (const std::string& id : reads) EXPECT_EQ(ts.definedBy.at(id), kOpCustomIndex) << id;
}

// Partitions are the runtime's (table mode): the layer hands the driver the
// application's geometries, so geometry and primitive indices stay the
// driver's.
TEST(LayerMode, GeometryIndexReadsStayTheDrivers) {
  const auto input = compileSource(R"(#version 460
#extension GL_EXT_ray_query : require
layout(local_size_x = 1) in;
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(set = 0, binding = 1, std430) buffer Out { int result[]; };
void main() {
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, 0u, 0xFF, vec3(0), 0.0, vec3(0, 0, -1), 1.0);
  while (rayQueryProceedEXT(q)) result[0] = rayQueryGetIntersectionGeometryIndexEXT(q, false);
  result[1] = rayQueryGetIntersectionGeometryIndexEXT(q, true);
}
)",
                                   "geometry_index.comp");
  const auto reads = resultsOf(input, kOpGeometryIndex);
  ASSERT_EQ(reads.size(), 2u);
  LoweringOptions layer;
  layer.backend = ommx::RegistryBackend{kRegistry};
  auto l = lower(input, layer);
  ASSERT_TRUE(l.ok()) << l.message();
  const Summary ls = summarize(l->spirv);
  for (const std::string& id : reads) EXPECT_EQ(ls.definedBy.at(id), kOpGeometryIndex) << id;
  auto t = lower(input);
  ASSERT_TRUE(t.ok()) << t.message();
  const Summary ts = summarize(t->spirv);
  for (const std::string& id : reads) EXPECT_EQ(ts.definedBy.at(id), "OpFunctionCall") << id;
}

// An application that already uses buffer references: its addressing model
// and its own pointer types stay, the registry's are added beside them.
TEST(LayerMode, ModulesUsingDeviceAddressesKeepWorking) {
  const auto input = compileSource(R"(#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_opacity_micromap : require
layout(local_size_x = 1) in;
layout(buffer_reference) buffer Node;
layout(buffer_reference, std430) buffer Node { Node next; uint value; };
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(push_constant) uniform P { Node head; } pc;
void main() {
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, gl_RayFlagsForceOpacityMicromap2StateEXT, 0xFF, vec3(0), 0.0,
                        vec3(0, 0, -1), 1.0);
  uint n = 0u;
  while (rayQueryProceedEXT(q)) n += uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, false));
  pc.head.next.value = n;
}
)",
                                   "device_addresses.comp");
  ASSERT_EQ(summarize(input).addressing, "PhysicalStorageBuffer64");
  for (TargetEnv env : {TargetEnv::kVulkan1_2, TargetEnv::kVulkan1_3}) {
    LoweringOptions o;
    o.backend = ommx::RegistryBackend{kRegistry};
    o.validation.targetEnv = env;
    auto r = lower(input, o);  // validates
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(summarize(r->spirv).addressing, "PhysicalStorageBuffer64");
    EXPECT_EQ(r->stats.fusedProceedSites, 1u);
    EXPECT_EQ(r->stats.customIndexSites, 1u);
    auto t = lower(input, LoweringOptions{.validation = {.targetEnv = env}});
    ASSERT_TRUE(t.ok()) << t.message();
  }
}

TEST(LayerMode, OptionsAreCheckedWithPreciseErrors) {
  const auto input = compileShaderFile("omm_shape.comp");
  struct Case {
    LoweringOptions options;
    const char* expected;
  } cases[] = {
      {{.backend = ommx::RegistryBackend{0}},
       "LoweringOptions::backend: RegistryBackend::address 0 is not a device address"},
      {{.backend = ommx::RegistryBackend{0x1004}},
       "LoweringOptions::backend: RegistryBackend::address 0x1004 is not 8-byte aligned"},
  };
  for (const Case& c : cases) {
    auto r = lower(input, c.options);
    ASSERT_FALSE(r.ok()) << c.expected;
    EXPECT_NE(r.message().find(c.expected), std::string::npos) << r.message();
    EXPECT_EQ(r.message().rfind("error: ", 0), 0u) << r.message();
  }
}

// A module without ray queries is left as it is in layer mode too: no
// addressing model change for a module that reads no registry.
TEST(LayerMode, ModuleWithoutRayQueriesIsUnchanged) {
  const auto plain = compileSource(
      "#version 460\nlayout(local_size_x=1) in; layout(set=0,binding=0) buffer B { uint x; };\n"
      "void main() { x = 1u; }\n",
      "plain.comp");
  LoweringOptions o;
  o.backend = ommx::RegistryBackend{kRegistry};
  auto r = lower(plain, o);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->spirv, plain);
}

// ---- mayNeedMicromapLowering ------------------------------------------------

TEST(MayNeedMicromapLowering, FindsRayQueriesFromTheCapabilitiesAlone) {
  for (const char* file : {"omm_shape.comp", "omm_shape_khr_spec.comp", "stages/omm_stage.frag",
                           "stages/omm_stage.rgen"})
    EXPECT_TRUE(mayNeedMicromapLowering(compileShaderFile(file))) << file;
  const auto plain = compileSource(
      "#version 460\nlayout(local_size_x=1) in; layout(set=0,binding=0) buffer B { uint x; };\n"
      "void main() { x = 1u; }\n",
      "plain.comp");
  EXPECT_FALSE(mayNeedMicromapLowering(plain));
  // A ray tracing pipeline stage without ray queries.
  const auto miss = compileSource(
      "#version 460\n#extension GL_EXT_ray_tracing : require\n"
      "layout(location = 0) rayPayloadInEXT vec3 c;\nvoid main() { c = vec3(0); }\n",
      "miss.rmiss");
  ASSERT_FALSE(miss.empty());
  EXPECT_FALSE(mayNeedMicromapLowering(miss));
}

// What the layer and the pass read from the capability section.
TEST(MayNeedMicromapLowering, ScanCapabilitiesTellsRayQueriesMicromapsAndRayTracing) {
  const CapabilityScan query = scanCapabilities(compileShaderFile("omm_shape.comp"));
  EXPECT_TRUE(query.rayQuery);
  EXPECT_TRUE(query.opacityMicromap);
  EXPECT_FALSE(query.rayTracing);
  const auto miss = compileSource(
      "#version 460\n#extension GL_EXT_ray_tracing : require\n"
      "layout(location = 0) rayPayloadInEXT vec3 c;\nvoid main() { c = vec3(0); }\n",
      "miss.rmiss");
  const CapabilityScan stage = scanCapabilities(miss);
  EXPECT_TRUE(stage.rayTracing);
  EXPECT_FALSE(stage.rayQuery);
  EXPECT_FALSE(stage.opacityMicromap);
  // A section cut short ends the scan: what follows is not read.
  auto cut = miss;
  cut[5] = (1u << 16) | SpvOpCapability;  // a 1-word OpCapability first
  EXPECT_FALSE(scanCapabilities(cut).rayTracing);
  auto notSpirv = miss;
  notSpirv[0] = 0;
  EXPECT_FALSE(scanCapabilities(notSpirv).rayTracing);
}

TEST(MayNeedMicromapLowering, MalformedInputIsNotLoweredAndDoesNotCrash) {
  const auto valid = compileShaderFile("omm_shape.comp");
  EXPECT_FALSE(mayNeedMicromapLowering({}));
  EXPECT_FALSE(mayNeedMicromapLowering(std::span(valid).first(4)));
  auto badMagic = valid;
  badMagic[0] = 0x03022307;
  EXPECT_FALSE(mayNeedMicromapLowering(badMagic));
  auto zeroCount = valid;
  zeroCount[5] &= 0xFFFFu;  // the first OpCapability has word count 0
  EXPECT_FALSE(mayNeedMicromapLowering(zeroCount));
  auto pastEnd = std::vector<uint32_t>(valid.begin(), valid.begin() + 6);
  pastEnd[5] = (3u << 16) | 17u;  // OpCapability of 3 words in a 6-word module
  EXPECT_FALSE(mayNeedMicromapLowering(pastEnd));
  std::mt19937 rng(5);
  for (int i = 0; i < 20000; ++i) {  // no crash, no read past the span (ASan in the fuzz build)
    std::vector<uint32_t> w(valid.begin(), valid.begin() + std::min<size_t>(valid.size(), 40));
    w.resize(rng() % w.size());
    for (auto& x : w)
      if (rng() % 8 == 0) x = rng();
    (void)mayNeedMicromapLowering(w);
  }
}

// A ray query handed to a function as a pointer and as a value (an OpLoad of
// the query, copied, stored by the callee into a ray-query variable of its
// own): lowered and valid, the call passing a shadow after each, the by-value
// one its flags as a uint. gpu_tests' GpuLowering.RayQueryHandedToAWrapperFunction
// runs it.
TEST(Lowering, RayQueryHandedToAFunctionByPointerAndByValue) {
  const std::vector<uint32_t> in(std::begin(kOmmShapeWrapperFunctionSpv),
                                 std::end(kOmmShapeWrapperFunctionSpv));
  LoweringOptions o;
  o.backend = ommx::TableBackend{.set = 1};
  auto r = lower(in, o);
  ASSERT_TRUE(r.ok()) << r.message();
  const std::string text = disassemble(r->spirv, false);
  // The wrapper: the function with a by-value ray-query parameter.
  std::string uintType, rayQueryType, function, wrapper;
  uint32_t uintParameters = 0;
  for (const auto& t : instructionsOf(text, "OpTypeInt"))
    if (t[3] == "32" && t[4] == "0") uintType = t[0];
  for (const auto& t : instructionsOf(text, "OpTypeRayQueryKHR")) rayQueryType = t[0];
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    const auto inst = instructionsOf(line, "OpFunction");
    if (!inst.empty()) function = inst[0][0];
    for (const auto& p : instructionsOf(line, "OpFunctionParameter")) {
      if (p[3] == rayQueryType) wrapper = function;
      if (function == wrapper && p[3] == uintType) ++uintParameters;
    }
  }
  ASSERT_FALSE(wrapper.empty());
  EXPECT_EQ(uintParameters, 1u);      // the by-value query's flags, right after it
  std::vector<size_t> callArguments;  // %r = OpFunctionCall %type %function <arguments>
  for (const auto& call : instructionsOf(text, "OpFunctionCall"))
    if (call[4] == wrapper) callArguments.push_back(call.size() - 5);
  // wrapper(q, q's shadow, value, value's flags, flags)
  EXPECT_EQ(callArguments, std::vector<size_t>{5u});

  // A ray-query value the pass cannot follow (selected between two) is
  // refused, naming the instruction and the value:
  //   %copy = OpCopyObject %rq %v  ->  %copy = OpCopyObject %rq %copy
  // (itself: the value no longer comes from a ray query).
  std::string inText = disassemble(in, false), edited;
  std::istringstream inLines(inText);
  for (std::string line; std::getline(inLines, line);) {
    const auto copy = instructionsOf(line, "OpCopyObject");
    if (!copy.empty()) line = copy[0][0] + " = OpCopyObject " + copy[0][3] + " " + copy[0][0];
    edited += line + "\n";
  }
  const std::vector<uint32_t> select = ommx::test::assemble(edited, in[1]);
  auto refused = lower(select, o);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("OpCopyObject"), std::string::npos) << refused.message();
}
