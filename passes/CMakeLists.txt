# ommx::passes — the SPIR-V lowering pass (RayQueryLowering) and ommx-opt.
find_package(SPIRV-Tools REQUIRED)

# The GLSL helpers the pass links into shaders, compiled once at build time
# per backend: the runtime's table buffer, the layer's registry.
ommx_embed_shader(lowering_library_h library/lowering_library.comp kOmmxLoweringLibrary)
ommx_embed_shader(lowering_library_registry_h library/lowering_library.comp
                  kOmmxLoweringLibraryRegistry DEFINES OMMX_LIBRARY_REGISTRY)
# The ray-tracing lowering's helpers and the any-hit shader it supplies.
ommx_embed_shader(ray_tracing_library_h library/ray_tracing_library.comp kOmmxRayTracingLibrary)
ommx_embed_shader(ray_tracing_library_registry_h library/ray_tracing_library.comp
                  kOmmxRayTracingLibraryRegistry DEFINES OMMX_LIBRARY_REGISTRY)
ommx_embed_shader(supplied_any_hit_h library/supplied_any_hit.rahit kOmmxSuppliedAnyHit)

add_library(ommx_passes STATIC
  src/control_flow.cpp
  src/spirv_module.cpp
  src/module_builder.cpp
  src/library_linker.cpp
  src/table_binding.cpp
  src/module_requirements.cpp
  src/helper_library.cpp
  src/prefilter.cpp
  src/validation.cpp
  src/lower_ray_queries.cpp
  src/ray_tracing_stage.cpp
  src/ray_tracing_pipeline.cpp
  src/ray_tracing_create_info.cpp
  ${lowering_library_h} ${lowering_library_registry_h} ${ray_tracing_library_h}
  ${ray_tracing_library_registry_h} ${supplied_any_hit_h})
add_library(ommx::passes ALIAS ommx_passes)
target_include_directories(ommx_passes
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE src ${CMAKE_CURRENT_BINARY_DIR}/shaders)
target_link_libraries(ommx_passes PUBLIC ommx_core PRIVATE SPIRV-Tools-static)
set_target_properties(ommx_passes PROPERTIES EXPORT_NAME passes)

if(OMMX_BUILD_TOOLS)
  add_executable(ommx-opt tools/ommx_opt.cpp)
  target_include_directories(ommx-opt PRIVATE tools)
  target_link_libraries(ommx-opt PRIVATE ommx_passes)
  target_compile_definitions(ommx-opt PRIVATE OMMX_VERSION="${PROJECT_VERSION}")
endif()

# The coverage-guided fuzz target (clang only; scripts/fuzz.sh builds and runs it).
if(OMMX_FUZZ)
  add_executable(ommx-fuzz-lower fuzz/lower_fuzzer.cpp)
  target_link_libraries(ommx-fuzz-lower PRIVATE ommx_passes)
  target_link_options(ommx-fuzz-lower PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
