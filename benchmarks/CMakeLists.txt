find_package(benchmark REQUIRED)
find_package(SPIRV-Tools-opt REQUIRED)
add_executable(ommx-bench-lowering lowering_benchmark.cpp)
target_link_libraries(ommx-bench-lowering PRIVATE ommx_glslc SPIRV-Tools-opt SPIRV-Tools-static benchmark::benchmark)

add_executable(ommx-bench-bake bake_benchmark.cpp)
target_link_libraries(ommx-bench-bake PRIVATE ommx_assets)
target_compile_definitions(ommx-bench-bake PRIVATE OMMX_TESTDATA_DIR="${CMAKE_SOURCE_DIR}/../shared/testdata")
