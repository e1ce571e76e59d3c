# ommx::glslc — a GLSL front door (glslang) for GL_EXT_opacity_micromap and
# GL_EXT_opacity_micromap_ray_query_mode, which glslang 12 cannot compile;
# ommx-glslc on top of it.
find_package(Threads REQUIRED)  # glslang's package config needs it and does not ask
find_package(glslang REQUIRED)

add_library(ommx_glslc STATIC src/glsl_frontend.cpp)
add_library(ommx::glslc ALIAS ommx_glslc)
target_include_directories(ommx_glslc
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  # The front door writes its declarations with the pass's module builder
  # (an internal header of ommx_passes, compiled into it).
  PRIVATE src ${PROJECT_SOURCE_DIR}/passes/src)
target_link_libraries(ommx_glslc PUBLIC ommx_passes
  PRIVATE glslang::glslang glslang::SPIRV glslang::glslang-default-resource-limits)
set_target_properties(ommx_glslc PROPERTIES EXPORT_NAME glslc)

# ommx-glslc is also a build tool: the tests and the trace tool compile
# their KHR-mode shaders with it, so it is built whenever they are.
add_executable(ommx-glslc tools/ommx_glslc.cpp)
target_include_directories(ommx-glslc PRIVATE ${PROJECT_SOURCE_DIR}/passes/tools)
target_link_libraries(ommx-glslc PRIVATE ommx_glslc)
target_compile_definitions(ommx-glslc PRIVATE OMMX_VERSION="${PROJECT_VERSION}")
