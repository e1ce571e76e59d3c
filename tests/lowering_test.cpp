// The lowering pass on the CPU: every stage, what must not survive, the
// refusals, malformed input, and thread safety.
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <functional>
#include <iterator>
#include <random>
#include <set>
#include <thread>

#include "ommx/glslc/glsl_frontend.h"
#include "ommx/passes/lower_opacity_micromap.h"

using namespace ommx;

namespace {

std::vector<uint32_t> compileFile(const std::string& relative,
                                  TargetEnv env = TargetEnv::kVulkan1_2) {
  const std::string path = std::string(OMMX_TEST_SHADER_DIR) + "/" + relative;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  const std::string source((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  GlslCompileOptions o;
  o.fileName = path;
  o.includeDirs = {OMMX_GLSL_DIR};
  o.targetEnv = env;
  auto r = compileGlsl(source, o);
  EXPECT_TRUE(r.ok()) << r.message();
  return r.ok() ? r->spirv : std::vector<uint32_t>{};
}

// Everything of the extension the output must not contain.
void expectNoTraceOfTheExtension(const std::vector<uint32_t>& w) {
  ASSERT_GE(w.size(), 5u);
  std::set<uint32_t> uintConstantsWith0x400;
  for (size_t at = 5; at < w.size();) {
    const uint32_t count = w[at] >> 16, op = w[at] & 0xFFFF;
    ASSERT_GT(count, 0u);
    if (op == 17 /*OpCapability*/) {
      EXPECT_NE(w[at + 1], 5381u) << "capability RayTracingOpacityMicromapEXT survived";
      EXPECT_NE(w[at + 1], 6032u) << "capability 6032 survived";
    }
    if (op == 10 /*OpExtension*/ || op == 4 /*OpSourceExtension*/) {
      const std::string s(reinterpret_cast<const char*>(&w[at + 1]));
      EXPECT_EQ(s.find("opacity_micromap"), std::string::npos) << s;
    }
    if (op == 331 /*OpExecutionModeId*/) {
      EXPECT_NE(w[at + 2], 6031u) << "OpacityMicromapIdKHR survived";
    }
    if (op == 43 /*OpConstant*/ && count == 4 && (w[at + 3] & 0x400u))
      uintConstantsWith0x400.insert(w[at + 2]);
    if (op == 4473 /*OpRayQueryInitializeKHR*/) {
      EXPECT_FALSE(uintConstantsWith0x400.count(w[at + 3]))
          << "flag 0x400 reaches OpRayQueryInitializeKHR";
    }
    at += count;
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
      const auto input = compileFile(file, env);
      LoweringOptions o;
      o.targetEnv = env;  // validation is on by default
      auto r = lower(input, o);
      ASSERT_TRUE(r.ok()) << r.message();
      EXPECT_GT(r->stats.proceedSites, 0u);
      EXPECT_GT(r->stats.initializeSites, 0u);
      expectNoTraceOfTheExtension(r->spirv);
    }
  }
}

TEST(Lowering, KhrSpecConstantKeepsItsSpecId) {
  auto r = lower(compileFile("omm_shape_khr_spec.comp"));
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.semantics, MicromapSemantics::kKhr);
  bool found = false;
  const auto& w = r->spirv;
  for (size_t at = 5; at < w.size(); at += w[at] >> 16)
    if ((w[at] & 0xFFFF) == 71 /*OpDecorate*/ && w[at + 2] == 1 /*SpecId*/ && w[at + 3] == 7)
      found = true;
  EXPECT_TRUE(found) << "SpecId 7 of gl_EnableOpacityMicromapEXT is gone";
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
    auto r = lower(compiled->spirv);  // validates
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r->stats.fusedProceedSites, shape.fused);
    EXPECT_GE(r->stats.proceedSites, r->stats.fusedProceedSites);
    EXPECT_GE(r->stats.proceedSites, 1u);
  }
}

TEST(Lowering, SendsAnyHitShadersToTheRayTracingLowering) {
  const auto input = compileFile("stages/anyhit.rahit");
  auto r = lower(input);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("error: word "), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("OpEntryPoint"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("needs the ray-tracing lowering"), std::string::npos) << r.message();
}

TEST(Lowering, RefusesTraceRayWithForce2State) {
  auto r = lower(compileFile("stages/trace_2state.rgen"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("OpTraceRayKHR"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("0x400"), std::string::npos) << r.message();
}

TEST(Lowering, TableBindingDefaultsAndCollisions) {
  const auto input = compileFile("omm_shape.comp");  // uses set 0, bindings 0..2
  auto r = lower(input);
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->stats.tableSet, 1u);
  EXPECT_EQ(r->stats.tableBinding, 0u);
  LoweringOptions o;
  o.tableSet = 0;
  o.tableBinding = 2;
  auto clash = lower(input, o);
  ASSERT_FALSE(clash.ok());
  EXPECT_NE(clash.message().find("descriptor set 0 binding 2 is already used"), std::string::npos)
      << clash.message();
  o.tableBinding = 3;
  auto ok = lower(input, o);
  ASSERT_TRUE(ok.ok()) << ok.message();
  EXPECT_EQ(ok->stats.tableSet, 0u);
  EXPECT_EQ(ok->stats.tableBinding, 3u);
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
  const auto input = compileFile("omm_shape_structured.comp");
  MicromapLowering lowering;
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
  const auto valid = compileFile("omm_shape.comp");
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
      {"unknown opcode", [](auto& w) { w[5] = (w[5] & 0xFFFF0000u) | 0x7FFF; }, "word 5"},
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
  for (const Malformation& m : corpus) {
    auto w = valid;
    m.mutate(w);
    auto r = lower(w);
    ASSERT_FALSE(r.ok()) << m.name;
    EXPECT_NE(r.message().find(m.expected), std::string::npos) << m.name << ": " << r.message();
    EXPECT_EQ(r.message().rfind("error: ", 0), 0u) << m.name << ": " << r.message();
  }
}

// A bounded in-process fuzz run (the libFuzzer target in passes/fuzz does the
// same coverage-guided): random corruptions of valid modules must give either
// a lowered module or an error, never a crash or a hang.
TEST(Lowering, SurvivesRandomCorruption) {
  const auto valid = compileFile("omm_shape_structured.comp");
  const auto khr = compileFile("omm_shape_khr_spec.comp");
  MicromapLowering lowering;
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
