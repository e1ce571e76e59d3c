cmake_minimum_required(VERSION 3.25)
project(ommx VERSION 0.1.0 DESCRIPTION "Opacity micromaps for every Vulkan device" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
add_compile_options(-Wall -Wextra -Wno-missing-field-initializers)
if(OMMX_FUZZ)
  # Instrument everything the fuzz target reaches.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Vulkan REQUIRED)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)

set(OMMX_GLSL_DIR ${CMAKE_SOURCE_DIR}/glsl)
set(OMMX_LAVAPIPE_ICD /usr/share/vulkan/icd.d/lvp_icd.json CACHE FILEPATH
    "lavapipe ICD manifest the GPU tests and samples select")
include(cmake/shaders.cmake)

add_subdirectory(runtime)
add_subdirectory(passes)
add_subdirectory(runtime/trace)
add_subdirectory(runtime/assets)
add_subdirectory(samples)
add_subdirectory(benchmarks)
add_subdirectory(layer)

enable_testing()
add_subdirectory(tests)
