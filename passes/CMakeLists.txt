find_package(SPIRV-Tools REQUIRED)
find_package(Threads REQUIRED)  # glslang's package config needs it and does not ask
find_package(glslang REQUIRED)

# The GLSL helpers the pass links into shaders, compiled once at build time.
ommx_embed_shader(lowering_library_h library/lowering_library.comp kOmmxLoweringLibrary)

add_library(ommx_passes STATIC
  src/control_flow.cpp
  src/spirv_module.cpp
  src/module_builder.cpp
  src/library_linker.cpp
  src/lower_opacity_micromap.cpp
  ${lowering_library_h})
target_include_directories(ommx_passes
  PUBLIC include
  PRIVATE src ${CMAKE_CURRENT_BINARY_DIR}/shaders ${OMMX_GLSL_DIR})
target_link_libraries(ommx_passes PUBLIC ommx_core PRIVATE SPIRV-Tools-static)

add_executable(ommx-opt tools/ommx_opt.cpp)
target_link_libraries(ommx-opt PRIVATE ommx_passes)
target_compile_definitions(ommx-opt PRIVATE OMMX_VERSION="${PROJECT_VERSION}")

# The GLSL front door for GL_EXT_opacity_micromap_ray_query_mode.
add_library(ommx_glsl STATIC src/glsl_frontend.cpp)
target_include_directories(ommx_glsl PUBLIC include PRIVATE src)
target_link_libraries(ommx_glsl PUBLIC ommx_passes
  PRIVATE glslang::glslang glslang::SPIRV glslang::glslang-default-resource-limits)

add_executable(ommx-glslc tools/ommx_glslc.cpp)
target_link_libraries(ommx-glslc PRIVATE ommx_glsl)
target_compile_definitions(ommx-glslc PRIVATE OMMX_VERSION="${PROJECT_VERSION}")

# The coverage-guided fuzz target (clang only; scripts/fuzz.sh builds and runs it).
option(OMMX_FUZZ "Build the libFuzzer target (needs clang)" OFF)
if(OMMX_FUZZ)
  add_executable(ommx-fuzz-lower fuzz/lower_fuzzer.cpp)
  target_link_libraries(ommx-fuzz-lower PRIVATE ommx_passes)
  target_link_options(ommx-fuzz-lower PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
