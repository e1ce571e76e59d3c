#include "rawvk/layer_path.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

namespace rawvk {
namespace fs = std::filesystem;

std::vector<std::string> ommxLayerSearchPath() {
  std::vector<std::string> dirs;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path prefix = exe.parent_path().parent_path();
    dirs.push_back((prefix / "layer").string());
    dirs.push_back((prefix / "share/vulkan/explicit_layer.d").string());
  }
  dirs.push_back(RAWVK_INSTALL_LAYER_DIR);
  return dirs;
}

std::string findOmmxLayerDir() {
  for (const std::string& dir : ommxLayerSearchPath()) {
    std::error_code ec;
    if (fs::is_regular_file(fs::path(dir) / kOmmxLayerManifest, ec)) return dir;
  }
  return {};
}

void addLayerPath(const std::string& dir) {
  const char* old = std::getenv("VK_ADD_LAYER_PATH");
  const std::string value = old && *old ? std::string(old) + ":" + dir : dir;
  setenv("VK_ADD_LAYER_PATH", value.c_str(), 1);
}

}  // namespace rawvk
