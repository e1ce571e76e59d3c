#include "chain_edit.h"

#include <vulkan/vk_layer.h>

#include "ommx/core/vk_maintenance5.h"

#include <algorithm>
#include <cstring>

namespace ommx::layer {

size_t structureSize(VkStructureType sType) {
  // An int switch: some cases are sTypes newer than the headers' enum.
  switch (int(sType)) {
#include "ommx_structure_sizes.inc"
    // The loader's links in instance and device create chains (vk_layer.h):
    // a copy carries the same link for the layers and driver below.
    case VK_STRUCTURE_TYPE_LOADER_INSTANCE_CREATE_INFO:
      return sizeof(VkLayerInstanceCreateInfo);
    case VK_STRUCTURE_TYPE_LOADER_DEVICE_CREATE_INFO:
      return sizeof(VkLayerDeviceCreateInfo);
#ifndef VK_KHR_maintenance5
    // Newer than the headers, edited by the layer (ommx/core/vk_maintenance5.h).
    case vk5::kStructureTypeBufferUsageFlags2CreateInfo:
      return sizeof(vk5::BufferUsageFlags2CreateInfo);
    case vk5::kStructureTypePipelineCreateFlags2CreateInfo:
      return sizeof(vk5::PipelineCreateFlags2CreateInfo);
    case vk5::kStructureTypePhysicalDeviceMaintenance5Features:
      return sizeof(vk5::PhysicalDeviceMaintenance5Features);
#endif
    default:
      return 0;
  }
}

ChainEdit::ChainEdit(const void* head, std::initializer_list<VkStructureType> edited)
    : head_(head) {
  // The copy ends at the last structure the caller may edit.
  size_t count = 0, last = 0;
  for (auto* s = static_cast<const VkBaseInStructure*>(head); s; s = s->pNext) {
    ++count;
    if (std::find(edited.begin(), edited.end(), s->sType) != edited.end()) last = count;
  }
  if (last == 0) return;  // nothing to edit: the driver gets the chain as it is
  size_t i = 0;
  for (auto* s = static_cast<const VkBaseInStructure*>(head); s && i < last; s = s->pNext, ++i)
    if (structureSize(s->sType) == 0) {
      copied_ = false;
      return;
    }
  VkBaseOutStructure* prev = nullptr;
  i = 0;
  for (auto* s = static_cast<const VkBaseInStructure*>(head); s && i < last; s = s->pNext, ++i) {
    const size_t size = structureSize(s->sType);
    storage_.push_back(std::make_unique<uint64_t[]>((size + 7) / 8));
    auto* copy = reinterpret_cast<VkBaseOutStructure*>(storage_.back().get());
    std::memcpy(copy, s, size);  // its pNext still names the application's next structure
    if (prev)
      prev->pNext = copy;
    else
      head_ = copy;
    prev = copy;
  }
}

ChainEdit::~ChainEdit() {
  for (auto it = unlinked_.rbegin(); it != unlinked_.rend(); ++it)
    if (it->prev) it->prev->pNext = it->removed;
  for (auto it = saved_.rbegin(); it != saved_.rend(); ++it)
    std::memcpy(it->where, it->bytes.get(), it->size);
}

void* ChainEdit::findStructure(VkStructureType sType, size_t size) {
  for (auto* s = static_cast<VkBaseOutStructure*>(const_cast<void*>(head_)); s; s = s->pNext) {
    if (s->sType != sType) continue;
    if (!copied_) {
      const bool known =
          std::any_of(saved_.begin(), saved_.end(), [&](const Saved& v) { return v.where == s; });
      if (!known) {
        Saved v{s, std::make_unique<uint64_t[]>((size + 7) / 8), size};
        std::memcpy(v.bytes.get(), s, size);
        saved_.push_back(std::move(v));
      }
    }
    return s;
  }
  return nullptr;
}

void ChainEdit::remove(VkStructureType sType) {
  VkBaseOutStructure* prev = nullptr;
  for (auto* s = static_cast<VkBaseOutStructure*>(const_cast<void*>(head_)); s;
       prev = s, s = s->pNext) {
    if (s->sType != sType) continue;
    if (prev) {
      // A copy's pNext, or (in place) the application's, put back later.
      if (!copied_) unlinked_.push_back({prev, s});
      prev->pNext = s->pNext;
    } else {
      head_ = s->pNext;  // the head is the layer's to choose
    }
    return;
  }
}

}  // namespace ommx::layer
