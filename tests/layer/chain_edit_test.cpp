// The layer's pNext chain editing (layer/src/chain_edit.h), on its own: the
// application's structures keep their contents, the driver's view changes.
#include "chain_edit.h"

#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

namespace {

using ommx::layer::ChainEdit;
using ommx::layer::structureSize;

// A structure of an sType no header knows (a newer extension's).
struct Unknown {
  VkStructureType sType = VkStructureType(1000999000);
  const void* pNext = nullptr;
  uint32_t payload = 7;
};

TEST(ChainEdit, SizesComeFromTheHeaders) {
  EXPECT_EQ(structureSize(VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO),
            sizeof(VkShaderModuleCreateInfo));
  EXPECT_EQ(structureSize(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES),
            sizeof(VkPhysicalDeviceVulkan12Features));
  EXPECT_EQ(structureSize(VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_TRIANGLES_OPACITY_MICROMAP_EXT),
            sizeof(VkAccelerationStructureTrianglesOpacityMicromapEXT));
  EXPECT_EQ(structureSize(Unknown{}.sType), 0u);
}

// subgroup size -> module -> validation cache: the module is edited.
TEST(ChainEdit, EditsACopyAndLinksOnToTheApplicationsTail) {
  VkShaderModuleValidationCacheCreateInfoEXT tail{
      VK_STRUCTURE_TYPE_SHADER_MODULE_VALIDATION_CACHE_CREATE_INFO_EXT};
  const uint32_t words[1] = {0};
  VkShaderModuleCreateInfo module{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO, &tail, 0, 4, words};
  VkPipelineShaderStageRequiredSubgroupSizeCreateInfo subgroup{
      VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_REQUIRED_SUBGROUP_SIZE_CREATE_INFO, &module, 8};
  const uint32_t lowered[2] = {1, 2};
  {
    ChainEdit edit(&subgroup, {VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO});
    EXPECT_TRUE(edit.copied());
    auto* m = edit.find<VkShaderModuleCreateInfo>(VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO);
    ASSERT_NE(m, nullptr);
    EXPECT_NE(m, &module);
    m->pCode = lowered;
    m->codeSize = 8;
    // The driver's chain: a copy of the subgroup structure, then the edited
    // module, then the application's own validation-cache structure.
    auto* head =
        static_cast<const VkPipelineShaderStageRequiredSubgroupSizeCreateInfo*>(edit.head());
    EXPECT_NE(head, &subgroup);
    EXPECT_EQ(head->requiredSubgroupSize, 8u);
    EXPECT_EQ(head->pNext, m);
    EXPECT_EQ(m->pNext, &tail);
    EXPECT_EQ(module.pCode, words);  // the application's is unchanged during the call
    EXPECT_EQ(subgroup.pNext, &module);
  }
  EXPECT_EQ(module.pCode, words);
  EXPECT_EQ(module.codeSize, 4u);
}

TEST(ChainEdit, RemovesFromACopy) {
  VkPhysicalDeviceOpacityMicromapFeaturesEXT omm{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT};
  VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  VkPhysicalDeviceAccelerationStructureFeaturesKHR as{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR, &f12};
  omm.pNext = &as;
  ChainEdit edit(&omm, {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT,
                        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES});
  edit.remove(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT);
  auto* c12 = edit.find<VkPhysicalDeviceVulkan12Features>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES);
  ASSERT_NE(c12, nullptr);
  c12->bufferDeviceAddress = VK_TRUE;
  int count = 0;
  for (auto* s = static_cast<const VkBaseInStructure*>(edit.head()); s; s = s->pNext, ++count)
    EXPECT_NE(s->sType, VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT);
  EXPECT_EQ(count, 2);
  EXPECT_EQ(f12.bufferDeviceAddress, VK_FALSE);
  EXPECT_EQ(omm.pNext, &as);
  EXPECT_EQ(as.pNext, &f12);
}

// A structure of unknown size before the edited one: the edit is made in
// place and undone when the ChainEdit goes.
TEST(ChainEdit, FallsBackToEditingInPlaceAndRestores) {
  VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO};
  VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES,
                                       &flags};
  Unknown unknown;
  unknown.pNext = &f12;
  {
    ChainEdit edit(&unknown, {VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO,
                              VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES});
    EXPECT_FALSE(edit.copied());
    EXPECT_EQ(edit.head(), &unknown);
    auto* f = edit.find<VkMemoryAllocateFlagsInfo>(VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO);
    ASSERT_EQ(f, &flags);
    f->flags = VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT;
    edit.remove(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES);
    EXPECT_EQ(unknown.pNext, &flags);
  }
  EXPECT_EQ(flags.flags, 0u);
  EXPECT_EQ(unknown.pNext, &f12);
  EXPECT_EQ(f12.pNext, &flags);
}

// An unknown structure after the last edited one is not copied, only linked.
TEST(ChainEdit, CopiesNothingPastTheLastEditedStructure) {
  Unknown unknown;
  VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO, &unknown};
  ChainEdit edit(&flags, {VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO});
  EXPECT_TRUE(edit.copied());
  auto* f = edit.find<VkMemoryAllocateFlagsInfo>(VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO);
  ASSERT_NE(f, nullptr);
  EXPECT_NE(f, &flags);
  EXPECT_EQ(f->pNext, &unknown);
  // Nothing to edit: the chain is passed as it is.
  ChainEdit none(&unknown, {VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO});
  EXPECT_EQ(none.head(), &unknown);
  EXPECT_EQ(none.find<VkMemoryAllocateFlagsInfo>(VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO),
            nullptr);
}

}  // namespace
