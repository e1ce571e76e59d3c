// The descriptor sets of a vkutil pipeline (compute or ray tracing): one set
// layout per set number up to the highest the bindings use, and, per
// dispatch or trace, a pool with one set per layout and the bindings written.
#pragma once

#include <vulkan/vulkan.h>

#include <map>
#include <span>
#include <vector>

#include "ommx/vkutil/compute.h"

namespace ommx::vk {

struct DescriptorLayouts {
  std::vector<VkDescriptorSetLayout> sets;
  std::map<VkDescriptorType, uint32_t> typeCounts;  // what a pool for one of each set needs
};

// Layouts for `bindings`, visible to `stages`. On error the layouts made so
// far stay in `out` for the caller to destroy.
Status createSetLayouts(VkDevice device, std::span<const DescriptorBinding> bindings,
                        VkShaderStageFlags stages, DescriptorLayouts& out);
void destroySetLayouts(VkDevice device, DescriptorLayouts& layouts);

// A pool holding one set per layout, with `bindings` written into them; the
// caller destroys `pool` after the work that uses the sets. No layouts: no
// pool, no sets.
Status allocateSets(VkDevice device, const DescriptorLayouts& layouts,
                    std::span<const DescriptorBinding> bindings, VkDescriptorPool& pool,
                    std::vector<VkDescriptorSet>& sets);

}  // namespace ommx::vk
