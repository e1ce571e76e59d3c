// The check matcher of tests/support/spirv_check.h: it passes what it should
// and fails, saying where, what it should.
#include <gtest/gtest.h>

#include "spirv_check.h"

using ommx::test::matchChecks;

namespace {

const char* kOutput = R"(OpCapability Shader
%uint = OpTypeInt 32 0
%uint_7 = OpConstant %uint 7
%main = OpFunction %void None %fn
%entry = OpLabel
%r = OpIAdd %uint %uint_7 %uint_7
OpReturn
OpFunctionEnd
)";

bool matches(const char* checks) { return matchChecks(kOutput, checks).ok; }

}  // namespace

TEST(SpirvCheck, CheckFindsLinesInOrder) {
  EXPECT_TRUE(matches("; CHECK: OpCapability Shader\n; CHECK: OpReturn"));
  EXPECT_TRUE(matches("; CHECK: OpConstant %uint 7"));  // within a line
  EXPECT_FALSE(matches("; CHECK: OpReturn\n; CHECK: OpCapability Shader"));
  EXPECT_FALSE(matches("; CHECK: OpConstant %uint 8"));
  // Each check starts on the line after the previous match.
  EXPECT_FALSE(matches("; CHECK: OpTypeInt\n; CHECK: OpTypeInt"));
}

TEST(SpirvCheck, CheckNextIsTheVeryNextLine) {
  EXPECT_TRUE(matches("; CHECK: OpFunction\n; CHECK-NEXT: OpLabel\n; CHECK-NEXT: OpIAdd"));
  EXPECT_FALSE(matches("; CHECK: OpFunction\n; CHECK-NEXT: OpIAdd"));
  EXPECT_FALSE(matches("; CHECK: OpFunctionEnd\n; CHECK-NEXT: OpReturn"));
  EXPECT_FALSE(matches("; CHECK-NEXT: OpCapability"));  // nothing to follow
}

TEST(SpirvCheck, CheckNotHoldsBetweenItsNeighbours) {
  EXPECT_TRUE(matches("; CHECK-NOT: OpKill"));
  EXPECT_FALSE(matches("; CHECK-NOT: OpReturn"));
  // Only between the previous match and the next one.
  EXPECT_TRUE(matches("; CHECK: OpLabel\n; CHECK-NOT: OpConstant\n; CHECK: OpReturn"));
  EXPECT_FALSE(matches("; CHECK: OpTypeInt\n; CHECK-NOT: OpConstant\n; CHECK: OpReturn"));
  EXPECT_TRUE(matches("; CHECK: OpReturn\n; CHECK-NOT: OpIAdd"));
  EXPECT_FALSE(matches("; CHECK: OpLabel\n; CHECK-NOT: OpIAdd"));
}

TEST(SpirvCheck, CheckDagMatchesInAnyOrderOnDistinctLines) {
  EXPECT_TRUE(matches("; CHECK-DAG: OpReturn\n; CHECK-DAG: OpCapability\n; CHECK: OpFunctionEnd"));
  // The next check starts after the group's last match.
  EXPECT_FALSE(matches("; CHECK-DAG: OpReturn\n; CHECK-DAG: OpCapability\n; CHECK: OpLabel"));
  // Two DAGs cannot take one line.
  EXPECT_FALSE(matches("; CHECK-DAG: OpConstant\n; CHECK-DAG: %uint 7"));
  EXPECT_FALSE(matches("; CHECK-DAG: OpKill"));
  // A NOT before the group holds up to the group's first match.
  EXPECT_FALSE(matches("; CHECK-NOT: OpTypeInt\n; CHECK-DAG: OpLabel\n; CHECK-DAG: OpReturn"));
  EXPECT_TRUE(matches("; CHECK-NOT: OpIAdd\n; CHECK-DAG: OpLabel\n; CHECK-DAG: OpReturn"));
}

TEST(SpirvCheck, CapturesAndUses) {
  EXPECT_TRUE(
      matches("; CHECK: [[c:%\\w+]] = OpConstant %uint 7\n; CHECK: OpIAdd %uint [[c]] [[c]]"));
  EXPECT_FALSE(matches("; CHECK: [[c:%\\w+]] = OpTypeInt 32 0\n; CHECK: OpIAdd %uint [[c]] [[c]]"));
  // A use matches the captured text exactly, not as a regex or a prefix.
  EXPECT_FALSE(matches("; CHECK: [[t:%\\w+]] = OpTypeInt\n; CHECK: [[t]]_8"));
  // Groups inside a capture's regex do not shift the captures after it.
  EXPECT_TRUE(
      matches("; CHECK: [[r:%(r|s)]] = OpIAdd [[t:%\\w+]] \n; CHECK-NEXT: OpReturn\n"
              "; CHECK: OpFunctionEnd\n; CHECK-NOT: [[r]] [[t]]"));
  // A use on the line of its capture.
  EXPECT_TRUE(matches("; CHECK: OpIAdd %uint [[a:%\\w+]] [[a]]"));
  EXPECT_FALSE(matches("; CHECK: OpConstant [[a:%\\w+]] [[a]]"));
  EXPECT_TRUE(matches("; CHECK: OpConstant {{%[a-z]+}} {{[0-9]+}}"));
  EXPECT_FALSE(matches("; CHECK: OpConstant {{%[0-9]+}}"));
}

TEST(SpirvCheck, BlanksMatchAnyRunOfBlanks) {
  EXPECT_TRUE(matchChecks("%a  =   OpLabel\n", "; CHECK: %a = OpLabel").ok);
  EXPECT_FALSE(matchChecks("%a=OpLabel\n", "; CHECK: %a = OpLabel").ok);
}

TEST(SpirvCheck, ErrorsOfTheChecksFail) {
  EXPECT_FALSE(matches(""));                                   // no directive
  EXPECT_FALSE(matches("; just a comment\nOpCapability"));     // no directive
  EXPECT_FALSE(matches("; CHECK: [[never]]"));                 // used before captured
  EXPECT_FALSE(matches("; CHECK-NOT: [[x:%\\w+]] = OpKill"));  // a NOT capturing
  EXPECT_FALSE(matches("; CHECK: [[x:%\\w+"));                 // unterminated
  EXPECT_FALSE(matches("; CHECK: {{(}}"));                     // bad regex
}

TEST(SpirvCheck, TheMessageShowsTheCheckAndWhereMatchingStopped) {
  const auto r = matchChecks(kOutput,
                             "; CHECK: OpFunction\n"
                             "; CHECK-NEXT: OpLabel\n"
                             "; CHECK-NEXT: OpReturn\n");
  ASSERT_FALSE(r.ok);
  EXPECT_NE(r.message.find("check line 3: ; CHECK-NEXT: OpReturn"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("the next line does not match"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("stopped after output line 5: %entry = OpLabel"), std::string::npos)
      << r.message;
  EXPECT_NE(r.message.find(">5: %entry = OpLabel"), std::string::npos) << r.message;
  const auto n = matchChecks(kOutput, "; CHECK-NOT: OpIAdd");
  ASSERT_FALSE(n.ok);
  EXPECT_NE(n.message.find("output line 6 matches: %r = OpIAdd"), std::string::npos) << n.message;
}

TEST(SpirvCheck, AssemblesAndDisassembles) {
  const auto words =
      ommx::test::assemble("OpCapability Shader\nOpMemoryModel Logical GLSL450\n", 0x00010300u);
  ASSERT_GE(words.size(), 5u);
  EXPECT_EQ(words[1], 0x00010300u);
  EXPECT_TRUE(ommx::test::spirvMatches(
      words, "; CHECK: OpCapability Shader\n; CHECK-NEXT: OpMemoryModel Logical GLSL450"));
  EXPECT_FALSE(ommx::test::spirvMatches(words, "; CHECK: OpCapability Kernel"));
  const std::vector<uint32_t> garbage = {0x07230203u, 0x00010500u, 0, 10, 0, 0xFFFF0001u};
  EXPECT_FALSE(ommx::test::spirvMatches(garbage, "; CHECK: OpCapability"));
  const auto decorations = ommx::test::instructionsOf(
      "OpDecorate %a Binding 0\n%x = OpDecorate\nOpName %a \"a\"\n", "OpDecorate");
  ASSERT_EQ(decorations.size(), 2u);
  EXPECT_EQ(decorations[0], (std::vector<std::string>{"OpDecorate", "%a", "Binding", "0"}));
}
