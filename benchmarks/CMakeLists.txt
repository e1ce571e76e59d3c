find_package(benchmark REQUIRED)
find_package(SPIRV-Tools-opt REQUIRED)
add_executable(ommx-bench-lowering lowering_benchmark.cpp)
target_link_libraries(ommx-bench-lowering PRIVATE ommx_glslc SPIRV-Tools-opt SPIRV-Tools-static benchmark::benchmark)

# The bake inputs are generated in code (bake_inputs.cpp): no data files.
add_library(ommx_bench_inputs STATIC bake_inputs.cpp)
target_include_directories(ommx_bench_inputs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ommx_bench_inputs PUBLIC ommx_assets)
add_executable(ommx-bench-bake bake_benchmark.cpp)
target_link_libraries(ommx-bench-bake PRIVATE ommx_bench_inputs)
