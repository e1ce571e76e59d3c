find_package(SPIRV-Tools REQUIRED)

# The GLSL helpers the pass links into shaders, compiled once at build time.
ommx_embed_shader(lowering_library_h library/lowering_library.comp kOmmxLoweringLibrary)

add_library(ommx_passes STATIC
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
