// A lavapipe device shared by the GPU tests of one process. Missing lavapipe
// or ray queries FAILS the test (never skips), and every test also fails if
// the validation layer reported anything while it ran.
#pragma once

#include <gtest/gtest.h>

#include <memory>

#include "ommx/vkutil/context.h"

class GpuTest : public ::testing::Test {
 protected:
  static ommx::vk::Context* context() {
    static auto created = ommx::vk::Context::create();
    if (!created.ok()) return nullptr;
    return created->get();
  }
  static std::string contextError() {
    auto c = ommx::vk::Context::create({.requireLavapipe = true, .validation = false});
    return c.ok() ? "device exists, unknown error" : c.message();
  }

  void SetUp() override {
    ctx_ = context();
    ASSERT_NE(ctx_, nullptr) << "no lavapipe device with ray queries: " << contextError();
    messagesBefore_ = ctx_->validationMessages().size();
  }
  void TearDown() override {
    if (!ctx_) return;
    auto messages = ctx_->validationMessages();
    for (size_t i = messagesBefore_; i < messages.size(); ++i)
      ADD_FAILURE() << "validation: " << messages[i];
  }

  ommx::vk::Context& ctx() { return *ctx_; }

 private:
  ommx::vk::Context* ctx_ = nullptr;
  size_t messagesBefore_ = 0;
};
