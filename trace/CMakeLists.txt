# ommx-trace: JSON scenes on the device and through the CPU reference, side by
# side. ommx_trace (not installed) is the library the conformance tests share.
find_package(nlohmann_json REQUIRED)
ommx_embed_glslc(trace_ext_h shaders/trace_ext.comp kTraceExtSpv)
ommx_embed_glslc(trace_khr_h shaders/trace_khr.comp kTraceKhrSpv)
# --pipeline: the same rays through a ray tracing pipeline (docs/ray-tracing.md).
set(trace_pipeline_headers)
foreach(stage IN ITEMS "rgen;Raygen" "rmiss;Miss" "rchit;ClosestHit" "rahit;AnyHit" "rint;Intersection")
  list(GET stage 0 ext)
  list(GET stage 1 name)
  ommx_embed_shader(header shaders/pipeline/trace.${ext} kTracePipeline${name}Spv)
  list(APPEND trace_pipeline_headers ${header})
endforeach()
add_library(ommx_trace STATIC src/device_scene.cpp src/layer_trace.cpp src/pipeline_trace.cpp
                              src/scene_json.cpp src/trace_io.cpp ${trace_ext_h} ${trace_khr_h}
                              ${trace_pipeline_headers})
target_include_directories(ommx_trace PUBLIC include PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders)
# layer_trace.cpp drives the layer through rawvk (Vulkan alone), never the runtime.
target_link_libraries(ommx_trace PUBLIC ommx_vkutil ommx_passes PRIVATE rawvk nlohmann_json::nlohmann_json)

if(OMMX_BUILD_TOOLS)
  add_executable(ommx-trace tools/ommx_trace.cpp)
  target_link_libraries(ommx-trace PRIVATE ommx_trace ommx_glslc)
  # --layer finds the layer in the build tree (bin/../layer): build it too.
  add_dependencies(ommx-trace VkLayer_ommx_opacity_micromap)
  # The default shader's include files are embedded at build time; --shader
  # files are compiled at run time with the installed GLSL module.
  target_compile_definitions(ommx-trace PRIVATE OMMX_GLSL_DIR="${OMMX_GLSL_DIR}"
                                                OMMX_TRACE_SHADER_DIR="${CMAKE_CURRENT_SOURCE_DIR}/shaders")
endif()

# The coverage-guided fuzz target of scene load + CPU reference (scripts/fuzz.sh
# scene). It compiles the parser itself so that it needs no Vulkan library.
if(OMMX_FUZZ)
  add_executable(ommx-fuzz-scene fuzz/scene_fuzzer.cpp src/scene_json.cpp)
  target_include_directories(ommx-fuzz-scene PRIVATE include)
  target_link_libraries(ommx-fuzz-scene PRIVATE ommx_core nlohmann_json::nlohmann_json)
  target_link_options(ommx-fuzz-scene PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
