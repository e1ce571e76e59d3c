// Reading the layer's settings (settings.h): one description per setting,
// one parser per value kind, the same message for a refused value whichever
// source gave it.
#include "settings.h"

#include <cctype>
#include <cstdlib>
#include <cstring>

#include "layer.h"

namespace ommx::layer {
namespace {

// A setting: its key, the older environment name, its kind and range.
struct Spec {
  const char* key;
  const char* alias;
  bool boolean;
  uint64_t minimum, maximum;  // integers
};

constexpr Spec kForceEnable{"force_enable", "OMMX_LAYER_FORCE_ENABLE", true, 0, 1};
constexpr Spec kMaxSubdivisionLevel{"max_subdivision_level", "OMMX_LAYER_MAX_SUBDIVISION_LEVEL",
                                    false, 3, 15};
constexpr Spec kDriverKeepsRayFlagBits{"driver_keeps_ray_flag_bits",
                                       "OMMX_LAYER_DRIVER_KEEPS_RAY_FLAG_BITS", true, 0, 1};
constexpr Spec kMaxBlas{"max_blas", "OMMX_LAYER_MAX_BLAS", false, 2, 1u << 24};
constexpr Spec kMaxTlas{"max_tlas", "OMMX_LAYER_MAX_TLAS", false, 2, OMMX_REG_MAX_SLOTS};

// VK_OMMX_OPACITY_MICROMAP_<KEY>: the Khronos layers' environment name of a
// setting (the layer name without "VK_LAYER_", then the key, upper-cased).
std::string environmentName(const char* key) {
  std::string name = std::string("VK_") + (kLayerName + std::strlen("VK_LAYER_")) + "_" + key;
  for (char& c : name) c = char(std::toupper(static_cast<unsigned char>(c)));
  return name;
}

// A value as text (the environment, or a STRING setting): 0/1/true/false
// for a boolean, a decimal integer in range otherwise.
std::optional<uint64_t> parseText(const Spec& spec, const char* text) {
  if (spec.boolean) {
    if (!std::strcmp(text, "1") || !std::strcmp(text, "true")) return 1;
    if (!std::strcmp(text, "0") || !std::strcmp(text, "false")) return 0;
    return std::nullopt;
  }
  if (!std::isdigit(static_cast<unsigned char>(*text))) return std::nullopt;
  char* end = nullptr;
  const unsigned long long n = std::strtoull(text, &end, 10);
  if (*end != '\0' || n < spec.minimum || n > spec.maximum) return std::nullopt;
  return n;
}

std::string expected(const Spec& spec) {
  return spec.boolean ? "not 0, 1, true or false"
                      : "not an integer in [" + std::to_string(spec.minimum) + ", " +
                            std::to_string(spec.maximum) + "]";
}

// The first VkLayerSettingEXT for `key` naming this layer.
const ext::LayerSetting* apiSetting(const VkInstanceCreateInfo& info, const char* key) {
  for (auto* s = static_cast<const VkBaseInStructure*>(info.pNext); s; s = s->pNext) {
    if (s->sType != ext::kStructureTypeLayerSettingsCreateInfo) continue;
    const auto* c = reinterpret_cast<const ext::LayerSettingsCreateInfo*>(s);
    for (uint32_t i = 0; i < c->settingCount; ++i) {
      const ext::LayerSetting& e = c->pSettings[i];
      if (e.pLayerName && e.pSettingName && !std::strcmp(e.pLayerName, kLayerName) &&
          !std::strcmp(e.pSettingName, key))
        return &e;
    }
  }
  return nullptr;
}

// The value of an API setting, whichever type the application gave it in.
std::optional<uint64_t> parseApi(const Spec& spec, const ext::LayerSetting& e, std::string& shown) {
  if (e.valueCount == 0 || !e.pValues) {
    shown = "(no value)";
    return std::nullopt;
  }
  int64_t v;
  switch (e.type) {
    case ext::kLayerSettingBool32:
    case ext::kLayerSettingUint32:
      v = *static_cast<const uint32_t*>(e.pValues);
      break;
    case ext::kLayerSettingInt32:
      v = *static_cast<const int32_t*>(e.pValues);
      break;
    case ext::kLayerSettingInt64:
      v = *static_cast<const int64_t*>(e.pValues);
      break;
    case ext::kLayerSettingUint64: {
      const uint64_t u = *static_cast<const uint64_t*>(e.pValues);
      v = u > uint64_t(INT64_MAX) ? INT64_MAX : int64_t(u);
      break;
    }
    case ext::kLayerSettingString: {
      const char* text = *static_cast<const char* const*>(e.pValues);
      shown = text ? text : "(null)";
      return text ? parseText(spec, text) : std::nullopt;
    }
    default:
      shown = "(a value of type " + std::to_string(int(e.type)) + ")";
      return std::nullopt;
  }
  shown = std::to_string(v);
  if (spec.boolean && e.type == ext::kLayerSettingBool32) return v != 0;
  if (v < 0 || uint64_t(v) < spec.minimum || uint64_t(v) > spec.maximum) return std::nullopt;
  return uint64_t(v);
}

// The setting from the first source that gives it; nullopt for none, or for
// a refused value (with its message).
std::optional<uint64_t> read(const Spec& spec, const VkInstanceCreateInfo& info,
                             const std::string& fallback, std::vector<std::string>& messages) {
  const std::string env = environmentName(spec.key);
  for (const std::string& name : {env, std::string(spec.alias)}) {
    const char* v = std::getenv(name.c_str());
    if (!v || !*v) continue;
    if (auto value = parseText(spec, v)) return value;
    messages.push_back(name + "=" + v + " is " + expected(spec) + "; using " + fallback);
    return std::nullopt;
  }
  if (const ext::LayerSetting* e = apiSetting(info, spec.key)) {
    std::string shown;
    if (auto value = parseApi(spec, *e, shown)) return value;
    messages.push_back(std::string("VkLayerSettingEXT ") + kLayerName + " " + spec.key + " = " +
                       shown + " is " + expected(spec) + "; using " + fallback);
  }
  return std::nullopt;
}

}  // namespace

Settings readSettings(const VkInstanceCreateInfo& info, std::vector<std::string>& messages) {
  Settings s;
  if (auto v = read(kForceEnable, info, "0", messages)) s.forceEnable = *v != 0;
  if (auto v = read(kMaxSubdivisionLevel, info, std::to_string(s.maxSubdivisionLevel), messages))
    s.maxSubdivisionLevel = uint32_t(*v);
  if (auto v = read(kDriverKeepsRayFlagBits, info, "the driver's known behaviour", messages))
    s.driverKeepsRayFlagBits = *v != 0;
  if (auto v = read(kMaxBlas, info, std::to_string(s.maxBlas), messages)) s.maxBlas = uint32_t(*v);
  if (auto v = read(kMaxTlas, info, std::to_string(s.maxTlas), messages)) s.maxTlas = uint32_t(*v);
  return s;
}

void reportInstanceMessages(const VkInstanceCreateInfo& info,
                            const std::vector<std::string>& messages) {
  for (const std::string& m : messages) {
    bool heard = false;
    for (auto* s = static_cast<const VkBaseInStructure*>(info.pNext); s; s = s->pNext) {
      if (s->sType != VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT) continue;
      const auto* c = reinterpret_cast<const VkDebugUtilsMessengerCreateInfoEXT*>(s);
      if (!c->pfnUserCallback ||
          !(c->messageSeverity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) ||
          !(c->messageType & VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT))
        continue;
      VkDebugUtilsMessengerCallbackDataEXT data{
          VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CALLBACK_DATA_EXT};
      data.pMessageIdName = kLayerName;
      data.pMessage = m.c_str();
      c->pfnUserCallback(VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT,
                         VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT, &data, c->pUserData);
      heard = true;
    }
    if (!heard) report(m);
  }
}

}  // namespace ommx::layer
