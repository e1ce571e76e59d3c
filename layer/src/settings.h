// The layer's settings: what each is, where it is read from, and the
// structure every part of the layer reads them from (InstanceData::settings,
// parsed once at vkCreateInstance; a device reads its instance's).
//
// Sources, the first that gives a setting winning (the order of the
// Khronos layers' settings library):
//   1. the environment: VK_OMMX_OPACITY_MICROMAP_<KEY> (the layer name
//      without VK_LAYER_, upper-cased, then the key upper-cased), or the
//      older OMMX_LAYER_<KEY> alias;
//   2. VK_EXT_layer_settings: VkLayerSettingEXT entries naming this layer in
//      VkLayerSettingsCreateInfoEXT structures chained to
//      VkInstanceCreateInfo;
//   3. the default.
// The keys are those of the manifest's features.settings
// (VkLayer_ommx_opacity_micromap.json.in) and docs/layer.md.
#pragma once

#include <vulkan/vulkan.h>

#include "ommx/registry_layout.h"

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace ommx::layer {

// VK_EXT_layer_settings as registry/vk.xml defines it; the 1.3.239 headers
// the layer builds against do not have it.
namespace ext {
inline constexpr VkStructureType kStructureTypeLayerSettingsCreateInfo =
    VkStructureType(1000496000);
enum LayerSettingType : int32_t {
  kLayerSettingBool32 = 0,
  kLayerSettingInt32 = 1,
  kLayerSettingInt64 = 2,
  kLayerSettingUint32 = 3,
  kLayerSettingUint64 = 4,
  kLayerSettingFloat32 = 5,
  kLayerSettingFloat64 = 6,
  kLayerSettingString = 7,
};
struct LayerSetting {  // VkLayerSettingEXT
  const char* pLayerName;
  const char* pSettingName;
  LayerSettingType type;
  uint32_t valueCount;
  const void* pValues;
};
struct LayerSettingsCreateInfo {  // VkLayerSettingsCreateInfoEXT
  VkStructureType sType;
  const void* pNext;
  uint32_t settingCount;
  const LayerSetting* pSettings;
};
static_assert(sizeof(LayerSettingType) == 4 && offsetof(LayerSetting, type) == 2 * sizeof(void*) &&
              offsetof(LayerSetting, valueCount) == 2 * sizeof(void*) + 4 &&
              offsetof(LayerSetting, pValues) == 2 * sizeof(void*) + 8 &&
              sizeof(LayerSetting) == 3 * sizeof(void*) + 8);
static_assert(offsetof(LayerSettingsCreateInfo, pNext) == offsetof(VkBaseInStructure, pNext) &&
              offsetof(LayerSettingsCreateInfo, settingCount) == 2 * sizeof(void*) &&
              offsetof(LayerSettingsCreateInfo, pSettings) == 3 * sizeof(void*) &&
              sizeof(LayerSettingsCreateInfo) == 4 * sizeof(void*));
#ifdef VK_EXT_layer_settings  // newer headers: the same layout
static_assert(sizeof(LayerSetting) == sizeof(VkLayerSettingEXT) &&
              sizeof(LayerSettingsCreateInfo) == sizeof(VkLayerSettingsCreateInfoEXT) &&
              kStructureTypeLayerSettingsCreateInfo ==
                  VK_STRUCTURE_TYPE_LAYER_SETTINGS_CREATE_INFO_EXT);
#endif
}  // namespace ext

struct Settings {
  // force_enable: emulate even where the driver has the extension (testing).
  bool forceEnable = false;
  // max_subdivision_level: the reported maxOpacity2State/4StateSubdivisionLevel,
  // 3 (the extension's minimum) to 15 (the emulation's maximum).
  uint32_t maxSubdivisionLevel = 12;
  // driver_keeps_ray_flag_bits: whether the driver keeps ray-flag bits it
  // does not know from OpTraceRayKHR to IncomingRayFlagsKHR; unset = known
  // from the driver (DeviceData::keepsUnknownRayFlagBits).
  std::optional<bool> driverKeepsRayFlagBits;
  // max_blas / max_tlas: registry capacities (registry.cpp).
  uint32_t maxBlas = OMMX_REG_DEFAULT_BLAS;
  uint32_t maxTlas = OMMX_REG_DEFAULT_SLOTS;
};

// The settings for an instance created with `info`. `messages` receives one
// line per value that is refused (its default is used instead).
Settings readSettings(const VkInstanceCreateInfo& info, std::vector<std::string>& messages);

// Gives `messages` to the debug-utils messengers chained to `info` (those
// the application has during vkCreateInstance) as warnings of this layer,
// or to stderr when none listens to warnings.
void reportInstanceMessages(const VkInstanceCreateInfo& info,
                            const std::vector<std::string>& messages);

}  // namespace ommx::layer
