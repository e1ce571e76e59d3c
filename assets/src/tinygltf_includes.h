// tinygltf with the packaged nlohmann-json and stb (libstb provides the
// implementations), in the order tinygltf needs them.
#pragma once

// clang-format off
#define TINYGLTF_NO_INCLUDE_JSON
#define TINYGLTF_NO_INCLUDE_STB_IMAGE
#define TINYGLTF_NO_INCLUDE_STB_IMAGE_WRITE
#include <nlohmann/json.hpp>
#include <stb_image.h>
#include <stb_image_write.h>
#include <tiny_gltf.h>
// clang-format on
