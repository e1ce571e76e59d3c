// The checks the GPU tests make on a scene harness's report (OmmReport,
// OmmPipelineReport, RegReport, RegPipelineReport): the run itself worked,
// every ray agreed with the C++ rules, and the cases were not degenerate —
// the outcomes named occurred at least once.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <initializer_list>
#include <numeric>
#include <string>
#include <type_traits>

#include "ommx/core/opacity_rules.h"

namespace ommx::test {

inline std::string outcomeName(uint32_t outcome) { return "outcome " + std::to_string(outcome); }
inline std::string outcomeName(CandidateOutcome outcome) { return toString(outcome); }

// No run error, no mismatching ray, and perOutcome[o] > 0 for each o of
// `occurring` (uint32_t indices or CandidateOutcome values).
template <class Report, class Outcomes>
void expectMatchesRulesWith(const Report& r, const Outcomes& occurring) {
  ASSERT_TRUE(r.error.empty()) << r.error;
  for (const auto& m : r.firstMismatches) ADD_FAILURE() << m;
  EXPECT_EQ(r.mismatches, 0u) << "of " << r.rays << " rays";
  for (const auto o : occurring) EXPECT_GT(r.perOutcome[uint32_t(o)], 0u) << outcomeName(o);
}

template <class Report>
void expectMatchesRules(const Report& r, std::initializer_list<uint32_t> occurring) {
  expectMatchesRulesWith(r, occurring);
}

template <class Report>
void expectMatchesRules(const Report& r, std::initializer_list<CandidateOutcome> occurring) {
  expectMatchesRulesWith(r, occurring);
}

// No run error and no mismatching ray, whichever outcomes occurred.
template <class Report>
void expectNoMismatches(const Report& r) {
  expectMatchesRules(r, std::initializer_list<uint32_t>{});
}

// Every outcome the report counts occurred: 0/1/2 for the ray query
// harnesses, each CandidateOutcome for the pipeline harnesses.
template <class Report>
void expectMatchesRules(const Report& r) {
  constexpr size_t kOutcomes = std::extent_v<decltype(Report::perOutcome)>;
  if constexpr (kOutcomes == 4) {
    expectMatchesRules(r, {CandidateOutcome::kIgnored, CandidateOutcome::kCulled,
                           CandidateOutcome::kOpaque, CandidateOutcome::kNonOpaque});
  } else {
    uint32_t all[kOutcomes];
    std::iota(std::begin(all), std::end(all), 0u);
    expectMatchesRulesWith(r, all);
  }
}

}  // namespace ommx::test
