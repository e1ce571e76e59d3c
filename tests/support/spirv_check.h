// Pinning a pass's output: the lowered module is disassembled (friendly
// names, no header) and matched against `; CHECK:` lines, a subset of
// LLVM's FileCheck / effcee as SPIRV-Tools' test/opt uses them:
//
//   ; CHECK:      <pattern>   the first line at or after the current one
//   ; CHECK-NEXT: <pattern>   exactly the line after the previous match
//   ; CHECK-NOT:  <pattern>   no line between the previous match and the
//                             next positive one (or the end) matches
//   ; CHECK-DAG:  <pattern>   consecutive DAGs match distinct lines in any
//                             order; the next check starts after the last
//
// A pattern matches anywhere within one line. In a pattern, `[[name:regex]]`
// captures what `regex` (ECMAScript) matches, `[[name]]` matches exactly the
// text captured before (on an earlier line or earlier on the same one), `{{regex}}` matches
// `regex`, and a run of blanks matches any run of blanks; everything else is literal. Matching is
// by line: a check after a match starts on the next line.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace ommx::test {

struct CheckResult {
  bool ok = false;
  // On failure: the check that failed (its line in the checks and its text),
  // why, where matching stopped in the output, then the output numbered.
  std::string message;
};

// Matches `output` (text, one instruction a line) against the directives of
// `checks`; lines of `checks` without a directive are ignored. Checks
// without any directive, a CHECK-NEXT with no match before it, a use of a
// name never captured and a capture in a CHECK-NOT are errors of the checks.
CheckResult matchChecks(std::string_view output, std::string_view checks);

// SPIR-V assembly to words. The version word is set to `version`
// (0x00010500: 1.5); the assembler's environment accepts every instruction
// up to 1.6. A failure is a test failure naming the assembler's message.
std::vector<uint32_t> assemble(const std::string& text, uint32_t version = 0x00010500u);

// The module's text as matchChecks reads it; on failure, "<disassembly
// failed: ...>". Without friendly names every id is its number (%42), so
// the ids of an input and of its lowering compare.
std::string disassemble(std::span<const uint32_t> words, bool friendlyNames = true);

// For EXPECT_TRUE: disassembles `words` and matches them against `checks`.
::testing::AssertionResult spirvMatches(std::span<const uint32_t> words, std::string_view checks);

// The lines of the disassembly that hold instruction `opcode` (e.g.
// "OpDecorate"), each split at blanks: {"%x", "=", "OpFoo", "%a", ...} or
// {"OpDecorate", "%x", "Binding", "0"}. For properties a check line cannot
// state (every constant operand of an instruction, counted).
std::vector<std::vector<std::string>> instructionsOf(std::string_view text,
                                                     std::string_view opcode);

}  // namespace ommx::test
