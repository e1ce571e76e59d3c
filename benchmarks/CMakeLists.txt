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

# The layer against the library API and the driver (docs in the source).
ommx_embed_glslc(bench_trace_ext_h ${PROJECT_SOURCE_DIR}/trace/shaders/trace_ext.comp kBenchTraceExtSpv
                 ${PROJECT_SOURCE_DIR}/trace/shaders/trace_body.glsl)
ommx_embed_shader(bench_foliage_h ${PROJECT_SOURCE_DIR}/samples/shaders/foliage.comp kBenchFoliageSpv)
ommx_embed_shader(bench_foliage_o_h ${PROJECT_SOURCE_DIR}/samples/shaders/foliage.comp
                  kBenchFoliageOptimizedSpv OPTIMIZE -O)
add_executable(ommx-bench-layer layer_benchmark.cpp layer_frame_scene.cpp library_frame.cpp
                                ${bench_trace_ext_h} ${bench_foliage_h} ${bench_foliage_o_h})
target_include_directories(ommx-bench-layer PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders)
target_link_libraries(ommx-bench-layer PRIVATE ommx_trace ommx_runtime ommx_passes rawvk)
add_dependencies(ommx-bench-layer VkLayer_ommx_opacity_micromap)
# `cmake --build build --target bench-layer` runs it on lavapipe.
add_custom_target(bench-layer
  COMMAND ${CMAKE_COMMAND} -E env VK_DRIVER_FILES=${OMMX_LAVAPIPE_ICD} $<TARGET_FILE:ommx-bench-layer>
  DEPENDS ommx-bench-layer USES_TERMINAL)

# Layer mode (the registry read through device addresses) against table mode
# on the same targets, built on the tests' harnesses (tests/omm_harness.h,
# tests/registry_harness.h); not part of the test suite.
find_package(GTest REQUIRED)  # tests/test_inputs.h reports a bad input micromap through gtest
set(OMMX_TESTS_DIR ${PROJECT_SOURCE_DIR}/tests)
ommx_embed_shader(bench_omm_shape_h ${OMMX_TESTS_DIR}/shaders/omm_shape.comp kBenchOmmShapeSpv)
add_executable(ommx-bench-layer-mode layer_mode_benchmark.cpp ${OMMX_TESTS_DIR}/omm_harness.cpp
                                     ${OMMX_TESTS_DIR}/registry_harness.cpp ${bench_omm_shape_h})
target_include_directories(ommx-bench-layer-mode PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders ${OMMX_TESTS_DIR})
target_link_libraries(ommx-bench-layer-mode PRIVATE ommx_vkutil ommx_passes GTest::gtest)
add_custom_target(bench-layer-mode
  COMMAND ${CMAKE_COMMAND} -E env VK_DRIVER_FILES=${OMMX_LAVAPIPE_ICD} $<TARGET_FILE:ommx-bench-layer-mode>
  DEPENDS ommx-bench-layer-mode USES_TERMINAL)
