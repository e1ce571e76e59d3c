// The VkSpecializationInfo of a vkutil pipeline's SpecializationValues (one
// 32-bit constant each), shared by the compute and ray tracing pipelines.
#pragma once

#include <vulkan/vulkan.h>

#include <span>
#include <vector>

#include "ommx/vkutil/compute.h"

namespace ommx::vk {

class Specialization {
 public:
  explicit Specialization(std::span<const SpecializationValue> constants) {
    for (const SpecializationValue& c : constants) {
      entries_.push_back({c.constantId, uint32_t(values_.size() * 4), 4});
      values_.push_back(c.value);
    }
    info_ = {uint32_t(entries_.size()), entries_.data(), values_.size() * 4, values_.data()};
  }
  // info_ points into the vectors.
  Specialization(const Specialization&) = delete;
  Specialization& operator=(const Specialization&) = delete;

  // For pSpecializationInfo: null when there are no constants.
  const VkSpecializationInfo* info() const { return entries_.empty() ? nullptr : &info_; }

 private:
  std::vector<VkSpecializationMapEntry> entries_;
  std::vector<uint32_t> values_;
  VkSpecializationInfo info_{};
};

}  // namespace ommx::vk
