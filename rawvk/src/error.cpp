#include "rawvk/error.h"

namespace rawvk {

const char* resultName(VkResult result) {
  switch (result) {
#define RAWVK_NAME(r) \
  case r:             \
    return #r;
    RAWVK_NAME(VK_SUCCESS)
    RAWVK_NAME(VK_NOT_READY)
    RAWVK_NAME(VK_TIMEOUT)
    RAWVK_NAME(VK_INCOMPLETE)
    RAWVK_NAME(VK_ERROR_OUT_OF_HOST_MEMORY)
    RAWVK_NAME(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    RAWVK_NAME(VK_ERROR_INITIALIZATION_FAILED)
    RAWVK_NAME(VK_ERROR_DEVICE_LOST)
    RAWVK_NAME(VK_ERROR_LAYER_NOT_PRESENT)
    RAWVK_NAME(VK_ERROR_EXTENSION_NOT_PRESENT)
    RAWVK_NAME(VK_ERROR_FEATURE_NOT_PRESENT)
    RAWVK_NAME(VK_ERROR_INCOMPATIBLE_DRIVER)
    RAWVK_NAME(VK_ERROR_UNKNOWN)
    RAWVK_NAME(VK_ERROR_INVALID_SHADER_NV)
    RAWVK_NAME(VK_ERROR_INVALID_OPAQUE_CAPTURE_ADDRESS)
#undef RAWVK_NAME
    default:
      return "VkResult (unnamed)";
  }
}

void check(VkResult result, const std::string& what) {
  if (result == VK_SUCCESS) return;
  std::string name = resultName(result);
  if (name == "VkResult (unnamed)") name = "VkResult " + std::to_string(int(result));
  throw Error(what + ": " + name);
}

}  // namespace rawvk
