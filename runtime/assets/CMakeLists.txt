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

# The coverage-guided fuzz target of load + bake (scripts/fuzz.sh gltf).
if(OMMX_FUZZ)
  add_executable(ommx-fuzz-gltf fuzz/gltf_fuzzer.cpp)
  target_include_directories(ommx-fuzz-gltf PRIVATE /usr/include/stb ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(ommx-fuzz-gltf PRIVATE ommx_assets nlohmann_json::nlohmann_json)
  target_link_options(ommx-fuzz-gltf PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
