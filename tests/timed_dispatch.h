// Dispatching a test's compute shader, optionally timed: the pipeline is
// created once (lavapipe compiles it with LLVM, which costs far more than a
// dispatch), then dispatched `repetitions` times; the fastest dispatch is
// the measurement, so that layer and table mode compare on traversal alone.
#pragma once

#include <algorithm>
#include <chrono>

#include "ommx/vkutil/compute.h"

inline ommx::Status timedDispatch(ommx::vk::Context& ctx, const ommx::vk::ComputeDispatch& d,
                                  uint32_t repetitions, double* fastestMs) {
  if (repetitions == 0) return ommx::vk::runCompute(ctx, d);
  auto pipeline = ommx::vk::ComputePipeline::create(ctx, d);
  if (!pipeline) return pipeline.status();
  double best = 1e300;
  for (uint32_t i = 0; i < repetitions; ++i) {
    const auto start = std::chrono::steady_clock::now();
    if (ommx::Status s = pipeline->dispatch(d); !s) return s;
    const std::chrono::duration<double, std::milli> ms = std::chrono::steady_clock::now() - start;
    best = std::min(best, ms.count());
  }
  *fastestMs = best;
  return {};
}
