# ommx::assets — baking micromaps from alpha textures, glTF
# EXT_mesh_opacity_micromap, and ommx-bake.
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)

add_library(ommx_assets STATIC src/bake.cpp src/gltf_micromap.cpp src/bake_png.cpp)
add_library(ommx::assets ALIAS ommx_assets)
target_include_directories(ommx_assets
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE src /usr/include/stb)
# stb (libstb-dev) is linked by name so the exported target needs no
# pkg-config imported target in the consumer.
target_link_libraries(ommx_assets PUBLIC ommx_core PRIVATE nlohmann_json::nlohmann_json stb Threads::Threads)
set_target_properties(ommx_assets PROPERTIES EXPORT_NAME assets)

if(OMMX_BUILD_TOOLS)
  add_executable(ommx-bake tools/ommx_bake.cpp)
  target_include_directories(ommx-bake PRIVATE src /usr/include/stb)
  target_link_libraries(ommx-bake PRIVATE ommx_assets nlohmann_json::nlohmann_json)
endif()
