#include "ommx/vkutil/sampled_image.h"

#include <cstring>
#include <string>
#include <utility>

#include "rawvk/basics.h"

namespace ommx::vk {
namespace {

constexpr VkFormat kFormat = VK_FORMAT_R32_SFLOAT;

}  // namespace

SampledImage& SampledImage::operator=(SampledImage&& other) noexcept {
  if (this != &other) {
    reset();
    device_ = std::exchange(other.device_, VK_NULL_HANDLE);
    image_ = std::exchange(other.image_, VK_NULL_HANDLE);
    memory_ = std::exchange(other.memory_, VK_NULL_HANDLE);
    view_ = std::exchange(other.view_, VK_NULL_HANDLE);
    sampler_ = std::exchange(other.sampler_, VK_NULL_HANDLE);
  }
  return *this;
}

void SampledImage::reset() {
  if (!device_) return;
  if (sampler_) vkDestroySampler(device_, sampler_, nullptr);
  if (view_) vkDestroyImageView(device_, view_, nullptr);
  if (image_) vkDestroyImage(device_, image_, nullptr);
  if (memory_) vkFreeMemory(device_, memory_, nullptr);
  device_ = VK_NULL_HANDLE;
  image_ = VK_NULL_HANDLE;
  memory_ = VK_NULL_HANDLE;
  view_ = VK_NULL_HANDLE;
  sampler_ = VK_NULL_HANDLE;
}

Result<SampledImage> SampledImage::create(Context& ctx, uint32_t width, uint32_t height,
                                          std::span<const float> texels) {
  if (width == 0 || height == 0 || texels.size() != size_t(width) * height)
    return Status::error("SampledImage: " + std::to_string(texels.size()) + " texels for " +
                         std::to_string(width) + "x" + std::to_string(height));
  VkFormatProperties fp;
  vkGetPhysicalDeviceFormatProperties(ctx.physicalDevice(), kFormat, &fp);
  const VkFormatFeatureFlags need = VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT |
                                    VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT |
                                    VK_FORMAT_FEATURE_TRANSFER_DST_BIT;
  if ((fp.optimalTilingFeatures & need) != need)
    return Status::error("SampledImage: the device cannot filter R32_SFLOAT textures linearly");

  SampledImage img;
  img.device_ = ctx.device();
  const VkImageCreateInfo ici = rawvk::sampledImageInfo(kFormat, width, height);
  if (VkResult r = vkCreateImage(img.device_, &ici, nullptr, &img.image_); r != VK_SUCCESS)
    return vkError("vkCreateImage", r);
  VkMemoryRequirements req;
  vkGetImageMemoryRequirements(img.device_, img.image_, &req);
  VkPhysicalDeviceMemoryProperties mp;
  vkGetPhysicalDeviceMemoryProperties(ctx.physicalDevice(), &mp);
  const uint32_t type = rawvk::findMemoryType(mp, req.memoryTypeBits, 0);
  if (type == UINT32_MAX) return Status::error("SampledImage: no memory type for the image");
  VkMemoryAllocateInfo mai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  mai.allocationSize = req.size;
  mai.memoryTypeIndex = type;
  if (VkResult r = vkAllocateMemory(img.device_, &mai, nullptr, &img.memory_); r != VK_SUCCESS)
    return vkError("vkAllocateMemory", r);
  vkBindImageMemory(img.device_, img.image_, img.memory_, 0);

  // Upload through a staging buffer, ending in SHADER_READ_ONLY_OPTIMAL.
  auto staging =
      ctx.createBuffer(texels.data(), texels.size_bytes(), VK_BUFFER_USAGE_TRANSFER_SRC_BIT);
  if (!staging) return staging.status();
  const VkImageSubresourceRange range{VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
  Status s = ctx.submitAndWait([&](VkCommandBuffer cmd) {
    VkImageMemoryBarrier toDst{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
    toDst.dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    toDst.oldLayout = VK_IMAGE_LAYOUT_UNDEFINED;
    toDst.newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
    toDst.srcQueueFamilyIndex = toDst.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    toDst.image = img.image_;
    toDst.subresourceRange = range;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0,
                         0, nullptr, 0, nullptr, 1, &toDst);
    VkBufferImageCopy copy{};
    copy.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    copy.imageExtent = {width, height, 1};
    vkCmdCopyBufferToImage(cmd, staging->handle(), img.image_, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                           1, &copy);
    VkImageMemoryBarrier toRead = toDst;
    toRead.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    toRead.dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
    toRead.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
    toRead.newLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
                         0, 0, nullptr, 0, nullptr, 1, &toRead);
  });
  if (!s) return s;

  VkImageViewCreateInfo vci{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
  vci.image = img.image_;
  vci.viewType = VK_IMAGE_VIEW_TYPE_2D;
  vci.format = kFormat;
  vci.subresourceRange = range;
  if (VkResult r = vkCreateImageView(img.device_, &vci, nullptr, &img.view_); r != VK_SUCCESS)
    return vkError("vkCreateImageView", r);
  VkSamplerCreateInfo sci{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
  sci.magFilter = sci.minFilter = VK_FILTER_LINEAR;
  sci.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
  sci.addressModeU = sci.addressModeV = sci.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  sci.maxLod = 0.0f;
  if (VkResult r = vkCreateSampler(img.device_, &sci, nullptr, &img.sampler_); r != VK_SUCCESS)
    return vkError("vkCreateSampler", r);
  return img;
}

}  // namespace ommx::vk
