# Scenes on the device and the CPU reference side by side: the library the
# conformance tests use, and ommx-trace.
find_package(nlohmann_json REQUIRED)
ommx_embed_glslc(trace_ext_h trace_ext.comp kTraceExtSpv)
ommx_embed_glslc(trace_khr_h trace_khr.comp kTraceKhrSpv)
add_library(ommx_trace STATIC device_scene.cpp scene_json.cpp ${trace_ext_h} ${trace_khr_h})
target_include_directories(ommx_trace PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders)
target_link_libraries(ommx_trace PUBLIC ommx_vk ommx_passes PRIVATE nlohmann_json::nlohmann_json)

add_executable(ommx-trace ommx_trace.cpp)
target_link_libraries(ommx-trace PRIVATE ommx_trace ommx_glsl)
target_compile_definitions(ommx-trace PRIVATE OMMX_GLSL_DIR="${OMMX_GLSL_DIR}"
                                              OMMX_TRACE_SHADER_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

# The coverage-guided fuzz target of scene load + CPU reference (scripts/fuzz.sh
# scene). It compiles the parser itself so that it needs no Vulkan library.
if(OMMX_FUZZ)
  add_executable(ommx-fuzz-scene fuzz/scene_fuzzer.cpp scene_json.cpp)
  target_link_libraries(ommx-fuzz-scene PRIVATE ommx_core nlohmann_json::nlohmann_json)
  target_link_options(ommx-fuzz-scene PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
