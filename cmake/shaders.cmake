# Build-time shader helpers; OMMX_CMAKE_DIR is this folder, so the functions
# work from a parent project (add_subdirectory) too.
set(OMMX_CMAKE_DIR ${CMAKE_CURRENT_LIST_DIR})

# ommx_embed_shader(<out-var> <source> <symbol> [DEFINES ...] [OPTIMIZE <spirv-opt flag>]
#                   [TARGET_ENV <env>...])
# Compiles GLSL to SPIR-V at build time with glslangValidator and writes a C
# header declaring `const uint32_t <symbol>[]`. <out-var> receives the
# header's path; add it to a target's sources. OPTIMIZE (-O, -Os) runs
# spirv-opt over the module first, for the shapes applications ship.
# TARGET_ENV (default vulkan1.2) is passed as glslang's --target-env, each
# value once: "vulkan1.1 spirv1.4" gives the SPIR-V 1.4 modules of Vulkan 1.1
# applications.
file(GLOB OMMX_GLSL_MODULES CONFIGURE_DEPENDS ${OMMX_GLSL_DIR}/ommx/*.glsl ${OMMX_GLSL_DIR}/ommx/*.h)

function(ommx_embed_shader out_var source symbol)
  cmake_parse_arguments(ARG "" "OPTIMIZE" "DEFINES;TARGET_ENV" ${ARGN})
  get_filename_component(abs ${source} ABSOLUTE)
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/shaders)
  set(header ${dir}/${symbol}.h)
  # Includes beside the shader and in the folder's shaders/.
  get_filename_component(source_dir ${abs} DIRECTORY)
  file(GLOB local_includes CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/shaders/*.glsl
       ${source_dir}/*.glsl)
  set(defines)
  foreach(d IN LISTS ARG_DEFINES)
    list(APPEND defines -D${d})
  endforeach()
  if(NOT ARG_TARGET_ENV)
    set(ARG_TARGET_ENV vulkan1.2)
  endif()
  set(envs)
  foreach(e IN LISTS ARG_TARGET_ENV)
    list(APPEND envs --target-env ${e})
  endforeach()
  # glslangValidator prints the file name on success; keep the log only on
  # failure. (No ';' in the script: it would split the CMake list.)
  set(compile sh -c "\"$0\" \"$@\" > \"${header}.log\" 2>&1 || (cat \"${header}.log\" && false)"
      ${GLSLANG_VALIDATOR} -V ${envs} -I${OMMX_GLSL_DIR} ${defines})
  if(ARG_OPTIMIZE)
    set(steps
      COMMAND ${compile} -o ${dir}/${symbol}.unoptimized.spv ${abs}
      COMMAND ${SPIRV_OPT} ${ARG_OPTIMIZE} ${dir}/${symbol}.unoptimized.spv -o ${dir}/${symbol}.spv
      COMMAND ${CMAKE_COMMAND} -DINPUT=${dir}/${symbol}.spv -DOUTPUT=${header} -DSYMBOL=${symbol}
              -P ${OMMX_CMAKE_DIR}/embed_binary.cmake)
  else()
    set(steps COMMAND ${compile} --vn ${symbol} -o ${header} ${abs})
  endif()
  add_custom_command(
    OUTPUT ${header}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${dir}
    ${steps}
    DEPENDS ${abs} ${OMMX_GLSL_MODULES} ${local_includes}
    COMMENT "glslangValidator ${ARG_OPTIMIZE} ${source} -> ${symbol}"
    VERBATIM)
  set(${out_var} ${header} PARENT_SCOPE)
endfunction()
find_program(SPIRV_OPT spirv-opt REQUIRED)

# ommx_embed_glslc(<out-var> <source> <symbol>): like ommx_embed_shader, but
# compiled with ommx-glslc (for GL_EXT_opacity_micromap_ray_query_mode).
function(ommx_embed_glslc out_var source symbol)
  get_filename_component(abs ${source} ABSOLUTE)
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/shaders)
  file(GLOB local_includes CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.glsl
       ${CMAKE_CURRENT_SOURCE_DIR}/shaders/*.glsl)
  add_custom_command(
    OUTPUT ${dir}/${symbol}.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${dir}
    COMMAND $<TARGET_FILE:ommx-glslc> -I${OMMX_GLSL_DIR} -o ${dir}/${symbol}.spv ${abs}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${dir}/${symbol}.spv -DOUTPUT=${dir}/${symbol}.h -DSYMBOL=${symbol}
            -P ${OMMX_CMAKE_DIR}/embed_binary.cmake
    DEPENDS ${abs} ${OMMX_GLSL_MODULES} ${local_includes} ${ARGN} ommx-glslc
    COMMENT "ommx-glslc ${source} -> ${symbol}"
    VERBATIM)
  set(${out_var} ${dir}/${symbol}.h PARENT_SCOPE)
endfunction()

# ommx_embed_spvasm(<out-var> <source.spvasm> <symbol>): SPIR-V assembly
# (for shapes glslang does not emit) assembled with spirv-as.
find_program(SPIRV_AS spirv-as REQUIRED)
function(ommx_embed_spvasm out_var source symbol)
  get_filename_component(abs ${source} ABSOLUTE)
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/shaders)
  add_custom_command(
    OUTPUT ${dir}/${symbol}.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${dir}
    COMMAND ${SPIRV_AS} --target-env vulkan1.2 ${abs} -o ${dir}/${symbol}.spv
    COMMAND ${CMAKE_COMMAND} -DINPUT=${dir}/${symbol}.spv -DOUTPUT=${dir}/${symbol}.h -DSYMBOL=${symbol}
            -P ${OMMX_CMAKE_DIR}/embed_binary.cmake
    DEPENDS ${abs}
    COMMENT "spirv-as ${source} -> ${symbol}"
    VERBATIM)
  set(${out_var} ${dir}/${symbol}.h PARENT_SCOPE)
endfunction()
