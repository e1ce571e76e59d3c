# ommx::core — the extension's rules on the host: bird curve, states, the
# opacity rules, micromaps (build, copy, serialization) and the CPU reference
# of traversal. No Vulkan device needed (only the Vulkan headers).
add_library(ommx_core STATIC
  src/bird_curve.cpp
  src/micromap.cpp
  src/opacity_rules.cpp
  src/reference.cpp)
add_library(ommx::core ALIAS ommx_core)
target_include_directories(ommx_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                            $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ommx_core PUBLIC ommx_shaders Vulkan::Headers)
set_target_properties(ommx_core PROPERTIES EXPORT_NAME core)
