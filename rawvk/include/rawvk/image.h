// A sampled 2D texture of one float channel (R32_SFLOAT, linear filtering,
// clamp to edge), uploaded once and left in SHADER_READ_ONLY_OPTIMAL.
#pragma once

#include <vulkan/vulkan.h>

#include <span>

#include "rawvk/device.h"

namespace rawvk {

class SampledImage {
 public:
  SampledImage(Device& device, uint32_t width, uint32_t height, std::span<const float> texels);
  ~SampledImage();
  SampledImage(const SampledImage&) = delete;
  SampledImage& operator=(const SampledImage&) = delete;

  VkImageView view() const { return view_; }
  VkSampler sampler() const { return sampler_; }

 private:
  void destroy();
  Device& device_;
  VkImage image_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  VkImageView view_ = VK_NULL_HANDLE;
  VkSampler sampler_ = VK_NULL_HANDLE;
};

}  // namespace rawvk
