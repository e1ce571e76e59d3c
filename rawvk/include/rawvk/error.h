// Errors of the raw-Vulkan helpers: one exception type whose message names
// the call, what it was for, and the VkResult.
#pragma once

#include <vulkan/vulkan.h>

#include <stdexcept>
#include <string>

namespace rawvk {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

const char* resultName(VkResult result);

// Throws "<what>: VK_ERROR_..." unless `result` is VK_SUCCESS.
void check(VkResult result, const std::string& what);

}  // namespace rawvk
