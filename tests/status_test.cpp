// Status and Result keep the promises of their header: an error always has a
// reason, and reading the value of an error stops the program instead of
// throwing across the API.
#include <gtest/gtest.h>

#include "ommx/core/status.h"

using ommx::Result;
using ommx::Status;

TEST(Status, OkAndError) {
  EXPECT_TRUE(Status().ok());
  const Status e = Status::error("micromap 3: level 16 is above 15");
  EXPECT_FALSE(e.ok());
  EXPECT_EQ(e.message(), "micromap 3: level 16 is above 15");
}

TEST(Result, ValueOrReason) {
  Result<int> v = 7;
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(*v, 7);
  EXPECT_TRUE(v.status().ok());
  EXPECT_TRUE(v.message().empty());
  Result<int> e = Status::error("bad input");
  EXPECT_FALSE(e.ok());
  EXPECT_EQ(e.message(), "bad input");
  EXPECT_EQ(e.status().message(), "bad input");
}

TEST(Result, MadeFromAnOkStatusIsAnErrorWithAReason) {
  Result<int> r = Status();
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.message().find("ok Status"), std::string::npos) << r.message();
}

TEST(ResultDeathTest, ValueOfAnErrorStopsWithItsMessage) {
  Result<int> e = Status::error("index 9 past the end");
  EXPECT_DEATH((void)e.value(), "value\\(\\) of a failed Result: index 9 past the end");
}
