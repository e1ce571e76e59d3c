# ommx::runtime — the host side on the application's device: micromap
# bindings on BLAS geometry and TLAS instances (SceneTables) and the table
# buffer the lowered shaders read.
add_library(ommx_runtime STATIC
  src/scene_tables.cpp
  src/table_buffer.cpp)
add_library(ommx::runtime ALIAS ommx_runtime)
target_include_directories(ommx_runtime PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                               $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ommx_runtime PUBLIC ommx_core Vulkan::Vulkan)
set_target_properties(ommx_runtime PROPERTIES EXPORT_NAME runtime)
