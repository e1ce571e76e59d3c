// Messages a test provokes on purpose: the layer reports bad input through
// the application's debug messenger, so such a test takes the message it
// expects (failing when it did not arrive) and every other one still fails
// the test in LayerTest::TearDown.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <mutex>
#include <string>

#include "harness.h"

namespace ommx_layer_test {

// Removes the messages containing `text`; fails unless there was one.
inline void expectMessage(const std::string& text) {
  std::lock_guard lock(gMessagesMutex);
  const auto matches = [&](const std::string& m) { return m.find(text) != std::string::npos; };
  const auto n = std::count_if(gMessages.begin(), gMessages.end(), matches);
  EXPECT_GT(n, 0) << "no message containing \"" << text << "\" arrived through the messenger";
  gMessages.erase(std::remove_if(gMessages.begin(), gMessages.end(), matches), gMessages.end());
}

}  // namespace ommx_layer_test
