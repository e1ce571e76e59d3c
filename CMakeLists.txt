cmake_minimum_required(VERSION 3.25)
project(ommx VERSION 0.2.0 DESCRIPTION "Opacity micromaps for every Vulkan device" LANGUAGES CXX)

# Everything below uses PROJECT_SOURCE_DIR / CMAKE_CURRENT_*, never
# CMAKE_SOURCE_DIR, so that a parent project can add_subdirectory(ommx).
option(OMMX_BUILD_TESTS "Build the test suite" ${PROJECT_IS_TOP_LEVEL})
option(OMMX_BUILD_SAMPLES "Build the samples (ommx-demo)" ${PROJECT_IS_TOP_LEVEL})
option(OMMX_BUILD_BENCHMARKS "Build the benchmarks" ${PROJECT_IS_TOP_LEVEL})
option(OMMX_BUILD_TOOLS "Build the command-line tools" ${PROJECT_IS_TOP_LEVEL})
option(OMMX_FUZZ "Build the libFuzzer targets (needs clang; scripts/fuzz.sh)" OFF)
option(OMMX_INSTALL "Generate the install rules and the CMake package" ${PROJECT_IS_TOP_LEVEL})

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # the static libraries link into the layer module
if(PROJECT_IS_TOP_LEVEL)
  if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE Release)
  endif()
  set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
endif()
add_compile_options(-Wall -Wextra -Wno-missing-field-initializers)
if(OMMX_FUZZ)
  # Instrument everything the fuzz targets reach.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
find_package(Vulkan REQUIRED)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)

set(OMMX_GLSL_DIR ${PROJECT_SOURCE_DIR}/glsl)
set(OMMX_LAVAPIPE_ICD /usr/share/vulkan/icd.d/lvp_icd.json CACHE FILEPATH
    "lavapipe ICD manifest the GPU tests and samples select")
include(cmake/shaders.cmake)

# The shader ABI and GLSL module: glsl/ommx/*.glsl plus the #define-only
# headers (constants.h, table_layout.h) that C++ and the pass include too.
add_library(ommx_shaders INTERFACE)
add_library(ommx::shaders ALIAS ommx_shaders)
target_include_directories(ommx_shaders INTERFACE $<BUILD_INTERFACE:${OMMX_GLSL_DIR}>
                                                  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(ommx_shaders PROPERTIES EXPORT_NAME shaders)

# Libraries, bottom up: core -> passes -> runtime, assets; glslc (glslang front door).
add_subdirectory(core)
add_subdirectory(passes)
add_subdirectory(glslc)
add_subdirectory(runtime)
add_subdirectory(assets)
add_subdirectory(layer)  # VK_LAYER_OMMX_opacity_micromap
if(OMMX_BUILD_TESTS OR OMMX_BUILD_SAMPLES OR OMMX_BUILD_TOOLS OR OMMX_BUILD_BENCHMARKS)
  add_subdirectory(vkutil)  # never installed: a small device/compute helper
  add_subdirectory(rawvk)   # never installed: Vulkan alone, as a user's program has it
  add_subdirectory(trace)
endif()
if(OMMX_BUILD_SAMPLES)
  add_subdirectory(samples)
endif()
if(OMMX_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(OMMX_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(OMMX_INSTALL)
  include(cmake/install.cmake)
endif()
