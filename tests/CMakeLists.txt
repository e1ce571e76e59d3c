find_package(GTest REQUIRED)
find_package(nlohmann_json REQUIRED)
include(GoogleTest)

set(OMMX_TESTDATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)

# Every test process selects lavapipe explicitly; the GPU tests fail (never
# skip) when it is missing or has no ray queries.
set(OMMX_TEST_ENV VK_DRIVER_FILES=${OMMX_LAVAPIPE_ICD} VK_ICD_FILENAMES=${OMMX_LAVAPIPE_ICD})

# The unit tests that need no GPU carry the label "host": scripts/sanitize.sh
# builds them alone with AddressSanitizer and UBSan (build/asan) and runs
# them there with `ctest -L host`.
set(OMMX_HOST_TESTS core_tests lowering_tests gltf_tests scene_json_tests chain_edit_tests)

function(ommx_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE OMMX_TESTDATA_DIR="${OMMX_TESTDATA_DIR}")
  set(labels)
  if(name IN_LIST OMMX_HOST_TESTS)
    set(labels LABELS host)
  endif()
  # (The labels come first: gtest_discover_tests splits the ENVIRONMENT list.)
  gtest_discover_tests(${name} PROPERTIES ${labels} ENVIRONMENT "${OMMX_TEST_ENV}" DISCOVERY_TIMEOUT 60)
endfunction()

ommx_test(core_tests
  SOURCES bird_curve_test.cpp micromap_state_test.cpp opacity_rules_test.cpp micromap_build_test.cpp
          runtime_test.cpp bake_test.cpp status_test.cpp
  LIBS ommx_runtime ommx_assets)

ommx_embed_shader(glsl_equivalence_h shaders/glsl_equivalence.comp kGlslEquivalenceSpv)
ommx_embed_shader(ray_query_smoke_h shaders/ray_query_smoke.comp kRayQuerySmokeSpv)
ommx_embed_shader(omm_shape_h shaders/omm_shape.comp kOmmShapeSpv)
ommx_embed_shader(hand_lookup_h shaders/hand_lookup.comp kHandLookupSpv)
ommx_embed_spvasm(omm_shape_fs_h shaders/omm_shape_function_storage.spvasm kOmmShapeFunctionStorageSpv)
ommx_embed_spvasm(omm_shape_hc_h shaders/omm_shape_header_condition.spvasm kOmmShapeHeaderConditionSpv)
ommx_embed_spvasm(omm_shape_wf_h shaders/omm_shape_wrapper_function.spvasm kOmmShapeWrapperFunctionSpv)
ommx_embed_shader(omm_shape_structured_h shaders/omm_shape_structured.comp kOmmShapeStructuredSpv)
ommx_embed_shader(omm_shape_c1_h shaders/omm_shape.comp kOmmShapeConstOpaque2StateSpv
  DEFINES "OMM_FLAGS=(gl_RayFlagsOpaqueEXT|gl_RayFlagsForceOpacityMicromap2StateEXT)")
ommx_embed_shader(omm_shape_c2_h shaders/omm_shape.comp kOmmShapeConst2StateCullNoOpaqueSpv
  DEFINES "OMM_FLAGS=(gl_RayFlagsCullNoOpaqueEXT|gl_RayFlagsForceOpacityMicromap2StateEXT)")
ommx_embed_shader(omm_shape_o_h shaders/omm_shape.comp kOmmShapeOptimizedSpv OPTIMIZE -O)
ommx_embed_shader(omm_shape_os_h shaders/omm_shape.comp kOmmShapeSizeOptimizedSpv OPTIMIZE -Os)
ommx_embed_shader(omm_shape_structured_o_h shaders/omm_shape_structured.comp kOmmShapeStructuredOptimizedSpv
                  OPTIMIZE -O)
# Layer mode's shape (custom index read back), as applications ship it:
# optimized, and as SPIR-V 1.4 (Vulkan 1.1 with VK_KHR_spirv_1_4) and 1.0,
# where device addresses need SPV_KHR_physical_storage_buffer.
ommx_embed_shader(registry_shape_o_h shaders/registry_shape.comp kRegistryShapeOptimizedSpv OPTIMIZE -O)
ommx_embed_shader(registry_shape_14_h shaders/registry_shape.comp kRegistryShapeSpirv14Spv
                  TARGET_ENV vulkan1.1 spirv1.4)
ommx_embed_shader(registry_shape_10_h shaders/registry_shape.comp kRegistryShapeSpirv10Spv
                  TARGET_ENV vulkan1.0)
ommx_test(gpu_tests
  SOURCES gpu_glsl_equivalence_test.cpp gpu_ray_query_test.cpp gpu_lowering_test.cpp omm_harness.cpp
          gpu_layer_mode_test.cpp registry_harness.cpp
          ${glsl_equivalence_h} ${ray_query_smoke_h} ${omm_shape_h} ${omm_shape_structured_h}
          ${omm_shape_c1_h} ${omm_shape_c2_h} ${hand_lookup_h} ${omm_shape_fs_h} ${omm_shape_hc_h}
          ${omm_shape_wf_h} ${omm_shape_o_h} ${omm_shape_os_h} ${omm_shape_structured_o_h} ${registry_shape_o_h}
          ${registry_shape_14_h} ${registry_shape_10_h}
  LIBS ommx_vkutil ommx_passes ommx_glslc)
target_compile_definitions(gpu_tests PRIVATE OMMX_TEST_SHADER_DIR="${CMAKE_CURRENT_SOURCE_DIR}/shaders"
                                             OMMX_GLSL_DIR="${OMMX_GLSL_DIR}")

# Ray tracing pipelines (docs/ray-tracing.md): the pipeline case shape.
set(OMMX_RT_SHADERS ${CMAKE_CURRENT_SOURCE_DIR}/shaders/rt)
ommx_embed_shader(omm_pipeline_rgen_h ${OMMX_RT_SHADERS}/omm_pipeline.rgen kOmmPipelineRaygenSpv)
ommx_embed_shader(omm_pipeline_c1_h ${OMMX_RT_SHADERS}/omm_pipeline.rgen kOmmPipelineConstOpaque2StateSpv
  DEFINES "OMM_FLAGS=(gl_RayFlagsOpaqueEXT|gl_RayFlagsForceOpacityMicromap2StateEXT)")
ommx_embed_shader(omm_pipeline_rmiss_h ${OMMX_RT_SHADERS}/omm_pipeline.rmiss kOmmPipelineMissSpv)
ommx_embed_shader(omm_pipeline_rchit_h ${OMMX_RT_SHADERS}/omm_pipeline.rchit kOmmPipelineClosestHitSpv)
ommx_embed_shader(omm_pipeline_rchit_rec_h ${OMMX_RT_SHADERS}/omm_pipeline.rchit
                  kOmmPipelineRecursiveClosestHitSpv DEFINES OMM_RECURSE)
ommx_embed_shader(omm_pipeline_rahit_h ${OMMX_RT_SHADERS}/omm_pipeline.rahit kOmmPipelineAnyHitSpv)
ommx_embed_shader(omm_pipeline_rahit_struct_h ${OMMX_RT_SHADERS}/omm_pipeline.rahit
                  kOmmPipelineAnyHitStructSpv DEFINES OMM_ATTRIBUTE_STRUCT)
ommx_embed_shader(omm_pipeline_rahit_floats_h ${OMMX_RT_SHADERS}/omm_pipeline.rahit
                  kOmmPipelineAnyHitFloatsSpv DEFINES OMM_ATTRIBUTE_FLOATS)
ommx_embed_shader(omm_pipeline_rint_h ${OMMX_RT_SHADERS}/omm_pipeline.rint kOmmPipelineIntersectionSpv)
ommx_test(gpu_pipeline_tests
  SOURCES gpu_pipeline_test.cpp omm_pipeline_harness.cpp omm_harness.cpp ${omm_pipeline_rgen_h}
          ${omm_pipeline_c1_h} ${omm_pipeline_rmiss_h} ${omm_pipeline_rchit_h} ${omm_pipeline_rchit_rec_h} ${omm_pipeline_rahit_h}
          ${omm_pipeline_rahit_struct_h} ${omm_pipeline_rahit_floats_h} ${omm_pipeline_rint_h}
  LIBS ommx_vkutil ommx_passes ommx_glslc)
target_compile_definitions(gpu_pipeline_tests PRIVATE
                           OMMX_TEST_SHADER_DIR="${CMAKE_CURRENT_SOURCE_DIR}/shaders"
                           OMMX_GLSL_DIR="${OMMX_GLSL_DIR}")

# Layer mode for ray tracing pipelines over a registry built by hand.
ommx_test(gpu_rt_layer_tests
  SOURCES gpu_rt_layer_mode_test.cpp registry_pipeline_harness.cpp registry_harness.cpp
          omm_harness.cpp ${omm_pipeline_rgen_h} ${omm_pipeline_rmiss_h} ${omm_pipeline_rchit_h}
          ${omm_pipeline_rahit_h} ${omm_pipeline_rint_h}
  LIBS ommx_vkutil ommx_passes)

find_package(SPIRV-Tools REQUIRED)  # spirv_compat_test assembles its modules
ommx_test(lowering_tests SOURCES lowering_test.cpp lowering_check_test.cpp ray_tracing_lowering_test.cpp ray_tracing_layer_mode_test.cpp spirv_compat_test.cpp support/spirv_check.cpp support/spirv_check_test.cpp ${omm_shape_wf_h} LIBS ommx_glslc ommx_passes SPIRV-Tools-static)
# lowering_check_test.cpp tests the passes' helper-library loader (passes/src).
target_include_directories(lowering_tests PRIVATE ${PROJECT_SOURCE_DIR}/passes/src)
target_compile_definitions(lowering_tests PRIVATE OMMX_TEST_SHADER_DIR="${CMAKE_CURRENT_SOURCE_DIR}/shaders"
                                                  OMMX_GLSL_DIR="${OMMX_GLSL_DIR}")

# Coverage-guided fuzzing for a bounded time: the lowering, glTF load + bake,
# scene load + CPU reference, about 2.5 minutes of fuzzing together (plus the
# clang build into <build>/fuzz the first time). A crash, a hang or an
# out-of-memory fails the test.
foreach(fuzz IN ITEMS "lower;Lowering;60" "gltf;GltfLoadAndBake;50" "scene;SceneAndReference;40")
  list(GET fuzz 0 target)
  list(GET fuzz 1 name)
  list(GET fuzz 2 seconds)
  add_test(NAME Fuzz.${name} COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh ${target} ${seconds}
                                     ${PROJECT_BINARY_DIR})
  set_tests_properties(Fuzz.${name} PROPERTIES TIMEOUT 1200)
endforeach()

ommx_embed_glslc(trace_value_h shaders/trace_proceed_as_value.comp kTraceProceedAsValueSpv
                 ${PROJECT_SOURCE_DIR}/trace/shaders/trace_body.glsl)
ommx_test(gpu_scene_tests SOURCES gpu_scene_test.cpp random_scene.cpp ${trace_value_h} LIBS ommx_trace)
target_compile_definitions(gpu_scene_tests PRIVATE OMMX_TEST_SCENE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scenes")

ommx_test(scene_json_tests SOURCES scene_json_test.cpp LIBS ommx_trace)

# ommx-trace's default EXT shader after spirv-opt -O, as a file for --shader.
set(trace_ext_o_spv ${CMAKE_CURRENT_BINARY_DIR}/shaders/trace_ext_optimized.spv)
add_custom_command(
  OUTPUT ${trace_ext_o_spv}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/shaders
  COMMAND $<TARGET_FILE:ommx-glslc> -I${OMMX_GLSL_DIR} -o ${trace_ext_o_spv}.unoptimized
          ${PROJECT_SOURCE_DIR}/trace/shaders/trace_ext.comp
  COMMAND ${SPIRV_OPT} -O ${trace_ext_o_spv}.unoptimized -o ${trace_ext_o_spv}
  DEPENDS ${PROJECT_SOURCE_DIR}/trace/shaders/trace_ext.comp
          ${PROJECT_SOURCE_DIR}/trace/shaders/trace_body.glsl ommx-glslc
  COMMENT "ommx-glslc + spirv-opt -O trace_ext.comp -> trace_ext_optimized.spv"
  VERBATIM)
add_custom_target(trace_ext_optimized_spv ALL DEPENDS ${trace_ext_o_spv})

# ommx-trace --check on every scene in tests/scenes: device and reference agree.
file(GLOB OMMX_TEST_SCENES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenes/*.json)
foreach(scene IN LISTS OMMX_TEST_SCENES)
  get_filename_component(name ${scene} NAME_WE)
  add_test(NAME TraceCheck.${name} COMMAND $<TARGET_FILE:ommx-trace> ${scene} --check)
  set_tests_properties(TraceCheck.${name} PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
  # The same scene through a lowered ray tracing pipeline (docs/ray-tracing.md).
  add_test(NAME TracePipelineCheck.${name} COMMAND $<TARGET_FILE:ommx-trace> ${scene} --pipeline --check)
  set_tests_properties(TracePipelineCheck.${name} PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
  # The same scene through VK_EXT_opacity_micromap and the layer (ommx-trace
  # finds it in the build tree), the validation layer below it.
  add_test(NAME TraceCheckLayer.${name} COMMAND $<TARGET_FILE:ommx-trace> ${scene} --layer --check)
  set_tests_properties(TraceCheckLayer.${name} PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
  # And through a ray tracing pipeline the layer lowers.
  add_test(NAME TracePipelineCheckLayer.${name}
           COMMAND $<TARGET_FILE:ommx-trace> ${scene} --pipeline --layer --check)
  set_tests_properties(TracePipelineCheckLayer.${name} PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
  # EXT scenes again with the shapes applications ship, which the layer must
  # lower as they come: proceed used as a value, and spirv-opt -O output.
  file(READ ${scene} scene_text)
  if(NOT scene_text MATCHES "\"mode\"[ ]*:[ ]*\"khr\"")
    add_test(NAME TraceCheckLayer.${name}.ProceedAsValue
             COMMAND $<TARGET_FILE:ommx-trace> ${scene} --layer --check
                     --shader ${CMAKE_CURRENT_SOURCE_DIR}/shaders/trace_proceed_as_value.comp)
    add_test(NAME TraceCheckLayer.${name}.OptimizedModule
             COMMAND $<TARGET_FILE:ommx-trace> ${scene} --layer --check --shader ${trace_ext_o_spv})
    set_tests_properties(TraceCheckLayer.${name}.ProceedAsValue TraceCheckLayer.${name}.OptimizedModule
                         PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
  endif()
endforeach()
# The same random scenes through the layer (found in the build tree).
ommx_test(layer_scene_tests SOURCES layer/layer_scene_test.cpp random_scene.cpp LIBS ommx_trace)
add_dependencies(layer_scene_tests VkLayer_ommx_opacity_micromap)
add_test(NAME TraceLayer.FailsWithoutTheLayer
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layer/trace_layer_missing_test.sh
                 $<TARGET_FILE:ommx-trace> ${CMAKE_CURRENT_SOURCE_DIR}/scenes/basic.json)
set_tests_properties(TraceLayer.FailsWithoutTheLayer PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")

# The user's program (samples/foliage_ext) against ommx-demo's ommx mode.
if(OMMX_BUILD_SAMPLES)
  add_test(NAME Sample.FoliageExtMatchesDemo
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layer/foliage_sample_test.sh
                   $<TARGET_FILE:ommx-demo> $<TARGET_FILE:foliage-ext>
                   ${PROJECT_BINARY_DIR}/foliage-sample-test)
  set_tests_properties(Sample.FoliageExtMatchesDemo PROPERTIES
                       ENVIRONMENT "${OMMX_TEST_ENV}" TIMEOUT 300)
  add_test(NAME Sample.FoliageSceneFileErrors
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layer/foliage_scene_file_test.sh
                   $<TARGET_FILE:ommx-demo> $<TARGET_FILE:foliage-ext>
                   ${PROJECT_BINARY_DIR}/foliage-scene-file-test)
  set_tests_properties(Sample.FoliageSceneFileErrors PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
endif()

ommx_test(gltf_tests SOURCES gltf_test.cpp LIBS ommx_assets)
target_include_directories(gltf_tests PRIVATE /usr/include/stb ${PROJECT_SOURCE_DIR}/assets/src)
target_link_libraries(gltf_tests PRIVATE nlohmann_json::nlohmann_json stb)
target_compile_definitions(gltf_tests PRIVATE OMMX_BAKE_TOOL="$<TARGET_FILE:ommx-bake>")
add_dependencies(gltf_tests ommx-bake)

add_test(NAME Cli.Tools COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE_DIR:ommx-opt>
                                 ${CMAKE_CURRENT_SOURCE_DIR}/shaders ${OMMX_GLSL_DIR})

# The package as other projects take it: an installed prefix found with
# find_package(ommx), and the source tree added with add_subdirectory.
add_test(NAME Package.FindPackage
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package/package_test.sh install ${PROJECT_BINARY_DIR}
                 ${PROJECT_BINARY_DIR}/package-test/find_package)
add_test(NAME Package.AddSubdirectory
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package/package_test.sh subdirectory ${PROJECT_SOURCE_DIR}
                 ${PROJECT_BINARY_DIR}/package-test/add_subdirectory)
set_tests_properties(Package.FindPackage Package.AddSubdirectory PROPERTIES TIMEOUT 900)
# The C++ sources in the repository's clang-format style (.clang-format).
add_test(NAME Format.ClangFormat COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/format_check.sh ${PROJECT_SOURCE_DIR})
add_test(NAME Setup.BackportsSource COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/setup_sources_test.sh
                                            ${PROJECT_SOURCE_DIR}/scripts/setup.sh)
# GCC 12 warns that the std::string inside Result<int>'s inactive Status may
# be used uninitialized when the variant holding an int is destroyed (a
# known false positive of its variant analysis at -O2 and above).
set_source_files_properties(status_test.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)

# The Vulkan layer, driven through the raw Vulkan API with the validation
# layer (synchronization validation on) below it; ommx core is only the
# oracle of expected micromap bytes.
ommx_embed_shader(app_push_h layer/shaders/app_push.comp kAppPushSpv)
# Shipped the way applications ship: optimized by spirv-opt -O.
ommx_embed_shader(layer_trace_h layer/shaders/trace.comp kLayerTraceSpv OPTIMIZE -O)
ommx_embed_shader(layer_trace_vert_h layer/shaders/trace.vert kLayerTraceVertSpv OPTIMIZE -O)
ommx_embed_shader(layer_trace_rgen_h layer/shaders/trace.rgen kLayerTraceRgenSpv OPTIMIZE -O)
set(layer_pipeline_h)
foreach(stage Rgen:rgen Ahit:rahit Chit:rchit Miss:rmiss)
  string(REPLACE ":" ";" parts ${stage})
  list(GET parts 0 symbol)
  list(GET parts 1 extension)
  ommx_embed_shader(h layer/shaders/pipeline.${extension} kPipeline${symbol}Spv OPTIMIZE -O)
  list(APPEND layer_pipeline_h ${h})
endforeach()
# The layer's trace shaders as real toolchains ship them (the module corpus
# of layer/corpus_test.cpp). ommx_layer_corpus(<symbol> SOURCES <file[:entry]>...
# FLAGS <glslangValidator flags>... [SPIRV_OPT <flag>]) compiles each source
# (an entry point other than main renamed from main), links several with
# spirv-link into one module, optionally runs spirv-opt, and embeds the
# result as `const uint32_t <symbol>[]`; the header joins layer_corpus_h.
set(layer_corpus_h)
set(layer_shaders ${CMAKE_CURRENT_SOURCE_DIR}/layer/shaders)
find_program(SPIRV_LINK spirv-link REQUIRED)
function(ommx_layer_corpus symbol)
  cmake_parse_arguments(ARG "" "SPIRV_OPT" "SOURCES;FLAGS" ${ARGN})
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/shaders/corpus)
  set(steps)
  set(parts)
  set(depends)
  foreach(source IN LISTS ARG_SOURCES)
    string(REPLACE ":" ";" pair ${source})
    list(GET pair 0 file)
    set(entry)
    list(LENGTH pair n)
    if(n GREATER 1)
      list(GET pair 1 name)
      set(entry -e ${name} --source-entrypoint main)
    endif()
    list(LENGTH parts index)
    set(part ${dir}/${symbol}.${index}.spv)
    list(APPEND steps COMMAND sh -c "\"$0\" \"$@\" > \"${part}.log\" 2>&1 || (cat \"${part}.log\" && false)"
         ${GLSLANG_VALIDATOR} -V ${ARG_FLAGS} ${entry} -I${layer_shaders} -I${OMMX_GLSL_DIR} -o ${part}
         ${layer_shaders}/${file})
    list(APPEND parts ${part})
    list(APPEND depends ${layer_shaders}/${file})
  endforeach()
  set(module ${dir}/${symbol}.spv)
  list(LENGTH parts n)
  if(n GREATER 1)
    list(APPEND steps COMMAND ${SPIRV_LINK} ${parts} -o ${module}.linked)
  else()
    list(APPEND steps COMMAND ${CMAKE_COMMAND} -E copy ${parts} ${module}.linked)
  endif()
  if(ARG_SPIRV_OPT)
    list(APPEND steps COMMAND ${SPIRV_OPT} ${ARG_SPIRV_OPT} ${module}.linked -o ${module})
  else()
    list(APPEND steps COMMAND ${CMAKE_COMMAND} -E copy ${module}.linked ${module})
  endif()
  set(header ${CMAKE_CURRENT_BINARY_DIR}/shaders/${symbol}.h)
  file(GLOB includes CONFIGURE_DEPENDS ${layer_shaders}/*.glsl)
  add_custom_command(
    OUTPUT ${header}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${dir}
    ${steps}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${module} -DOUTPUT=${header} -DSYMBOL=${symbol}
            -P ${OMMX_CMAKE_DIR}/embed_binary.cmake
    DEPENDS ${depends} ${includes}
    COMMENT "corpus ${symbol}: glslangValidator ${ARG_FLAGS} ${ARG_SPIRV_OPT}"
    VERBATIM)
  set(layer_corpus_h ${layer_corpus_h} ${header} PARENT_SCOPE)
endfunction()
# The compute trace shader: SPIR-V 1.3, 1.5 and 1.6, glslang's -Os, spirv-opt
# -O of the 1.3 module, debug info (-g) and NonSemantic debug info (-gVS),
# scalar and std140 layouts, buffer_reference reads, 8/16/64-bit integers,
# specialization constants, and two entry points (compute and vertex) linked
# into one module.
foreach(variant
    "Spirv13;vulkan1.1" "Spirv15;vulkan1.2" "Spirv16;vulkan1.3" "SizeOptimized;vulkan1.2;-Os"
    "DebugInfo;vulkan1.2;-g" "NonSemanticDebugInfo;vulkan1.3;-gVS"
    "Spirv16Scalar;vulkan1.3;-DTRACE_SCALAR" "Std140;vulkan1.2;-DTRACE_LAYOUT=std140"
    "BufferReference;vulkan1.2;-DTRACE_BUFFER_REFERENCE" "SmallTypes;vulkan1.2;-DTRACE_SMALL_TYPES"
    "Specialized;vulkan1.2;-DTRACE_SPECIALIZED")
  list(POP_FRONT variant name env)
  ommx_layer_corpus(kCorpusTrace${name}Spv SOURCES trace.comp FLAGS --target-env ${env} ${variant})
endforeach()
ommx_layer_corpus(kCorpusTraceSpirv13OptimizedSpv SOURCES trace.comp FLAGS --target-env vulkan1.1
                  SPIRV_OPT -O)
ommx_layer_corpus(kCorpusTraceTwoEntryPointsSpv SOURCES trace.comp:traceCompute trace.vert:traceVertex
                  FLAGS --target-env vulkan1.2)
# The ray tracing pipeline's stages (GL_EXT_ray_tracing needs SPIR-V 1.4:
# Vulkan 1.1 applications target spirv1.4), the same toolchain shapes, and
# an any-hit declaring hitAttributeEXT vec3.
foreach(variant
    "Spirv14;vulkan1.1;--target-env;spirv1.4" "Spirv15;vulkan1.2" "Spirv16;vulkan1.3"
    "SizeOptimized;vulkan1.2;-Os" "DebugInfo;vulkan1.2;-g" "NonSemanticDebugInfo;vulkan1.3;-gVS"
    "HitAttributeVec3;vulkan1.2;-DPIPELINE_HIT_ATTRIBUTE_VEC3")
  list(POP_FRONT variant name env)
  foreach(stage Rgen:rgen Miss:rmiss Chit:rchit Ahit:rahit)
    string(REPLACE ":" ";" parts ${stage})
    list(GET parts 0 stage_name)
    list(GET parts 1 extension)
    ommx_layer_corpus(kCorpusPipeline${name}${stage_name}Spv SOURCES pipeline.${extension}
                      FLAGS --target-env ${env} ${variant})
  endforeach()
endforeach()
foreach(stage Rgen:rgen Miss:rmiss Chit:rchit Ahit:rahit)
  string(REPLACE ":" ";" parts ${stage})
  list(GET parts 0 stage_name)
  list(GET parts 1 extension)
  ommx_layer_corpus(kCorpusPipelineSpirv14Optimized${stage_name}Spv SOURCES pipeline.${extension}
                    FLAGS --target-env vulkan1.1 --target-env spirv1.4 SPIRV_OPT -O)
endforeach()
ommx_test(layer_tests SOURCES layer/layer_test.cpp layer/traversal_test.cpp layer/corpus_test.cpp
          ${app_push_h} ${layer_trace_h} ${layer_trace_vert_h} ${layer_trace_rgen_h}
          ${layer_pipeline_h} ${layer_corpus_h}
          LIBS ommx::core rawvk Vulkan::Vulkan)
target_compile_definitions(layer_tests PRIVATE OMMX_LAYER_DIR="${PROJECT_BINARY_DIR}/layer")
add_dependencies(layer_tests VkLayer_ommx_opacity_micromap)
# The layer's chain editing on its own (the layer is a module; its source is
# compiled in, with the structure sizes generated for it).
ommx_test(chain_edit_tests SOURCES layer/chain_edit_test.cpp
          ${PROJECT_SOURCE_DIR}/layer/src/chain_edit.cpp LIBS ommx::core)
target_include_directories(chain_edit_tests PRIVATE ${PROJECT_SOURCE_DIR}/layer/src
                                                    ${PROJECT_BINARY_DIR}/layer)

# ommx-demo's two renderers at a small size: ommx's image must equal the alpha
# test's (the demo exits 1 otherwise); the pipeline one goes through
# RayTracingLowering (docs/ray-tracing.md).
if(TARGET ommx-demo)
  # With --alpha-layers the alpha test reads several (identical) layers: the
  # images must still be the one-layer images.
  foreach(mode IN ITEMS "RayQueries;" "RayTracingPipeline;--pipeline"
                        "RayQueriesAlphaLayers;--alpha-layers=3"
                        "RayTracingPipelineAlphaLayers;--pipeline;--alpha-layers=3")
    list(POP_FRONT mode name)
    set(flags)
    foreach(f IN LISTS mode)
      string(REPLACE "=" ";" f "${f}")
      list(APPEND flags ${f})
    endforeach()
    add_test(NAME Demo.${name}ImagesIdentical
             COMMAND $<TARGET_FILE:ommx-demo> ${flags} --width 96 --height 54 --repetitions 1
                     --out ${PROJECT_BINARY_DIR}/demo-test-${name})
    set_tests_properties(Demo.${name}ImagesIdentical PROPERTIES ENVIRONMENT "${OMMX_TEST_ENV}")
  endforeach()
endif()
