#include "rawvk/program.h"

#include "rawvk/basics.h"

namespace rawvk {

Program::Program(Device& device, const std::vector<Binding>& bindings, VkShaderStageFlags stages,
                 uint32_t pushBytes, VkPipelineBindPoint bindPoint)
    : device_(device), stages_(stages), pushBytes_(pushBytes), bindPoint_(bindPoint) {
  VkDevice dev = device_.device;
  set_ = createDescriptorSet(dev, bindings, stages_);
  const VkResult r = createPipelineLayout(dev, {&set_.layout, 1}, stages_, pushBytes_, &layout_);
  if (r != VK_SUCCESS) {
    destroyDescriptorSet(dev, set_);  // a constructor that throws runs no destructor
    check(r, "vkCreatePipelineLayout");
  }
}

Program::~Program() {
  VkDevice dev = device_.device;
  if (pipeline_) vkDestroyPipeline(dev, pipeline_, nullptr);
  if (layout_) vkDestroyPipelineLayout(dev, layout_, nullptr);
  destroyDescriptorSet(dev, set_);
}

void Program::bind(VkCommandBuffer cb, const void* push) const {
  vkCmdBindPipeline(cb, bindPoint_, pipeline_);
  vkCmdBindDescriptorSets(cb, bindPoint_, layout_, 0, 1, &set_.set, 0, nullptr);
  if (pushBytes_) vkCmdPushConstants(cb, layout_, stages_, 0, pushBytes_, push);
}

}  // namespace rawvk
