// A sampled 2D texture of one float channel with a bilinear, clamp-to-edge
// sampler and no mips: an alpha texture as a renderer's alpha test samples
// it (ommx-demo's texture mode). Bind it as COMBINED_IMAGE_SAMPLER.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <span>

#include "ommx/core/status.h"
#include "ommx/vkutil/context.h"

namespace ommx::vk {

class SampledImage {
 public:
  // `texels`: width * height values, rows from the top (v = 0) down.
  static Result<SampledImage> create(Context& context, uint32_t width, uint32_t height,
                                     std::span<const float> texels);
  SampledImage() = default;
  SampledImage(SampledImage&& other) noexcept { *this = std::move(other); }
  SampledImage& operator=(SampledImage&& other) noexcept;
  ~SampledImage() { reset(); }

  VkImageView view() const { return view_; }
  VkSampler sampler() const { return sampler_; }

 private:
  void reset();
  VkDevice device_ = VK_NULL_HANDLE;
  VkImage image_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  VkImageView view_ = VK_NULL_HANDLE;
  VkSampler sampler_ = VK_NULL_HANDLE;
};

}  // namespace ommx::vk
