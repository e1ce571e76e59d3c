# Assets: glTF with EXT_mesh_opacity_micromap, the baker's debug picture, ommx-bake.
find_package(nlohmann_json REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
add_library(ommx_assets STATIC gltf_micromap.cpp gltf_validate.cpp gltf_bake_input.cpp bake_png.cpp)
target_include_directories(ommx_assets PRIVATE /usr/include/stb)
target_link_libraries(ommx_assets PUBLIC ommx_core PRIVATE nlohmann_json::nlohmann_json PkgConfig::STB)

add_executable(ommx-bake ommx_bake.cpp)
target_include_directories(ommx-bake PRIVATE /usr/include/stb)
target_link_libraries(ommx-bake PRIVATE ommx_assets nlohmann_json::nlohmann_json)
