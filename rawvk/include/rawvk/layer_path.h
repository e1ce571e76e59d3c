// Where the ommx layer's manifest is, for a program that wants the layer
// without its user setting VK_ADD_LAYER_PATH: next to the program's build
// tree (build/bin -> build/layer), next to its install prefix
// (PREFIX/bin -> PREFIX/share/vulkan/explicit_layer.d), and the configured
// install location.
#pragma once

#include <string>
#include <vector>

namespace rawvk {

inline constexpr const char* kOmmxLayerName = "VK_LAYER_OMMX_opacity_micromap";
inline constexpr const char* kOmmxLayerManifest = "VkLayer_ommx_opacity_micromap.json";

// The folders searched, in order (for error messages).
std::vector<std::string> ommxLayerSearchPath();

// The first folder of ommxLayerSearchPath() holding the manifest, or "".
std::string findOmmxLayerDir();

// Appends `dir` to VK_ADD_LAYER_PATH (after any folders the user put there,
// which therefore win) before the first vkCreateInstance.
void addLayerPath(const std::string& dir);

}  // namespace rawvk
