#include "rawvk/image.h"

#include <string>

#include "rawvk/basics.h"

namespace rawvk {
namespace {
constexpr VkFormat kFormat = VK_FORMAT_R32_SFLOAT;
}

SampledImage::SampledImage(Device& device, uint32_t width, uint32_t height,
                           std::span<const float> texels)
    : device_(device) {
  if (width == 0 || height == 0 || texels.size() != size_t(width) * height)
    throw Error("SampledImage: " + std::to_string(texels.size()) + " texels for " +
                std::to_string(width) + "x" + std::to_string(height));
  VkDevice dev = device_.device;
  try {
    const VkImageCreateInfo ici = sampledImageInfo(kFormat, width, height);
    check(vkCreateImage(dev, &ici, nullptr, &image_), "vkCreateImage (R32_SFLOAT texture)");
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(dev, image_, &req);
    uint32_t type = 0;
    while (type < 32 && !(req.memoryTypeBits >> type & 1u)) ++type;
    VkMemoryAllocateInfo mai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, nullptr, req.size, type};
    check(vkAllocateMemory(dev, &mai, nullptr, &memory_), "vkAllocateMemory (texture)");
    check(vkBindImageMemory(dev, image_, memory_, 0), "vkBindImageMemory (texture)");

    Buffer* staging = device_.buffer(texels.size_bytes(), VK_BUFFER_USAGE_TRANSFER_SRC_BIT,
                                     "texture staging", texels.data());
    const VkImageSubresourceRange range{VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    VkCommandBuffer cb = device_.begin();
    imageBarrier(cb, image_, VK_PIPELINE_STAGE_2_NONE, VK_ACCESS_2_NONE,
                 VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
                 VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL);
    VkBufferImageCopy copy{};
    copy.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    copy.imageExtent = {width, height, 1};
    vkCmdCopyBufferToImage(cb, staging->buffer, image_, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1,
                           &copy);
    imageBarrier(cb, image_, VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
                 VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT, VK_ACCESS_2_SHADER_SAMPLED_READ_BIT,
                 VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL);
    device_.submitAndWait(cb);
    device_.release(staging);

    VkImageViewCreateInfo vci{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
    vci.image = image_;
    vci.viewType = VK_IMAGE_VIEW_TYPE_2D;
    vci.format = kFormat;
    vci.subresourceRange = range;
    check(vkCreateImageView(dev, &vci, nullptr, &view_), "vkCreateImageView (texture)");
    VkSamplerCreateInfo sci{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
    sci.magFilter = sci.minFilter = VK_FILTER_LINEAR;
    sci.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
    sci.addressModeU = sci.addressModeV = sci.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
    check(vkCreateSampler(dev, &sci, nullptr, &sampler_), "vkCreateSampler (texture)");
  } catch (...) {
    destroy();  // a constructor that throws runs no destructor
    throw;
  }
}

SampledImage::~SampledImage() { destroy(); }

void SampledImage::destroy() {
  VkDevice dev = device_.device;
  if (sampler_) vkDestroySampler(dev, sampler_, nullptr);
  if (view_) vkDestroyImageView(dev, view_, nullptr);
  if (image_) vkDestroyImage(dev, image_, nullptr);
  if (memory_) vkFreeMemory(dev, memory_, nullptr);
  sampler_ = VK_NULL_HANDLE, view_ = VK_NULL_HANDLE, image_ = VK_NULL_HANDLE;
  memory_ = VK_NULL_HANDLE;
}

}  // namespace rawvk
