// A small error type for everything the runtime validates: a message that
// names what was wrong and where, carried by value. The runtime never throws
// across its API; callers test `ok()`. Both types are [[nodiscard]]: a
// dropped Status is a dropped error.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <variant>

namespace ommx {

class [[nodiscard]] Status {
 public:
  Status() = default;
  static Status error(std::string message) { return Status(std::move(message)); }

  bool ok() const { return !failed_; }
  explicit operator bool() const { return ok(); }
  const std::string& message() const { return message_; }

 private:
  explicit Status(std::string message) : failed_(true), message_(std::move(message)) {}
  bool failed_ = false;
  std::string message_;
};

// Either a value or the Status that explains why there is none.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}
  // `error` must be an error: a Result made from an ok Status would hold
  // neither a value nor a reason, so it becomes an error that says so.
  Result(Status error)
      : v_(error.ok() ? Status::error("internal error: a Result was made from an ok Status")
                      : std::move(error)) {}

  bool ok() const { return v_.index() == 0; }
  explicit operator bool() const { return ok(); }
  // Precondition: ok(). Reading the value of an error is a programming
  // error; it stops the program with the error's message (it does not throw).
  T& value() & { return *checked(); }
  const T& value() const& { return *const_cast<Result*>(this)->checked(); }
  T&& value() && { return std::move(*checked()); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  Status status() const {
    const Status* error = std::get_if<1>(&v_);
    return error ? *error : Status();
  }
  const std::string& message() const {
    static const std::string empty;
    const Status* error = std::get_if<1>(&v_);
    return error ? error->message() : empty;
  }

 private:
  T* checked() {
    if (T* v = std::get_if<0>(&v_)) return v;
    std::fprintf(stderr, "ommx: value() of a failed Result: %s\n",
                 std::get<1>(v_).message().c_str());
    std::abort();
  }
  std::variant<T, Status> v_;
};

}  // namespace ommx
