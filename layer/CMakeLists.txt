# VK_LAYER_OMMX_opacity_micromap: an explicit Vulkan layer exposing
# VK_EXT_opacity_micromap on devices without it. Built as a module into
# build/layer/ next to its manifest, so VK_ADD_LAYER_PATH=build/layer finds it.
include(GNUInstallDirs)

set(layer_shaders)
set(build_passes Sizes Scan Records Data)
set(copy_passes Clone Serialize DeserializeHeader DeserializeBody)
foreach(pass IN ITEMS 0 1 2 3)
  list(GET build_passes ${pass} name)
  ommx_embed_shader(h shaders/build.comp kBuild${name}Spv DEFINES PASS=${pass})
  list(APPEND layer_shaders ${h})
  list(GET copy_passes ${pass} name)
  ommx_embed_shader(h shaders/copy.comp k${name}Spv DEFINES PASS=${pass})
  list(APPEND layer_shaders ${h})
endforeach()
ommx_embed_shader(h shaders/query.comp kQueryWriteSpv DEFINES PASS=0)
list(APPEND layer_shaders ${h})
ommx_embed_shader(h shaders/query.comp kQueryCopySpv DEFINES PASS=1)
list(APPEND layer_shaders ${h})
ommx_embed_shader(h shaders/acceleration.comp kIndexCopySpv DEFINES PASS=0)
list(APPEND layer_shaders ${h})
ommx_embed_shader(h shaders/acceleration.comp kInstancePrepSpv DEFINES PASS=1)
list(APPEND layer_shaders ${h})
ommx_embed_shader(h shaders/placeholder.comp kPlaceholderSpv)
list(APPEND layer_shaders ${h})

# The size of every structure the headers know, for copying pNext chains
# (src/chain_edit.h).
include(${PROJECT_SOURCE_DIR}/cmake/structure_sizes.cmake)
ommx_structure_sizes(${CMAKE_CURRENT_BINARY_DIR}/ommx_structure_sizes.inc)

# One file a concern; src/entry_points.h lists every entry point and the file
# its hook lives in.
add_library(VkLayer_ommx_opacity_micromap MODULE
  src/loader.cpp
  src/entry_points.cpp
  src/device.cpp
  src/translation.cpp
  src/command_buffers.cpp
  src/handles.cpp
  src/layer_work.cpp
  src/chain_edit.cpp
  src/micromaps.cpp
  src/memory.cpp
  src/registry.cpp
  src/settings.cpp
  src/acceleration_structures.cpp
  src/shader_modules.cpp
  src/ray_tracing_pipelines.cpp
  ${layer_shaders})
target_include_directories(VkLayer_ommx_opacity_micromap PRIVATE ${CMAKE_CURRENT_BINARY_DIR}
                                                                  ${OMMX_GLSL_DIR})
# The layer links the host micromap rules (sizes, version data) and the
# lowering pass statically.
set_target_properties(ommx_core ommx_passes PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(VkLayer_ommx_opacity_micromap PRIVATE ommx::core ommx::passes Vulkan::Headers)
set(layer_map ${CMAKE_CURRENT_SOURCE_DIR}/VkLayer_ommx_opacity_micromap.map)
# Only the three loader entry points leave the module; -Bsymbolic keeps the
# layer's calls to its own functions from binding to other layers' exports.
target_link_options(VkLayer_ommx_opacity_micromap PRIVATE -Wl,--version-script=${layer_map}
                    -Wl,-Bsymbolic -Wl,--no-undefined)
set_target_properties(VkLayer_ommx_opacity_micromap PROPERTIES
  LINK_DEPENDS ${layer_map}
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/layer
  CXX_VISIBILITY_PRESET hidden)

# Build-tree manifest: the library next to it.
set(OMMX_LAYER_LIBRARY_PATH ./libVkLayer_ommx_opacity_micromap.so)
configure_file(VkLayer_ommx_opacity_micromap.json.in
               ${PROJECT_BINARY_DIR}/layer/VkLayer_ommx_opacity_micromap.json @ONLY)
# Installed manifest: the library relative to the manifest (the loader
# resolves a relative path against the manifest's folder), so the install
# works under any prefix, including `cmake --install --prefix`.
file(RELATIVE_PATH layer_rel /${CMAKE_INSTALL_DATAROOTDIR}/vulkan/explicit_layer.d
     /${CMAKE_INSTALL_LIBDIR}/libVkLayer_ommx_opacity_micromap.so)
set(OMMX_LAYER_LIBRARY_PATH ${layer_rel})
configure_file(VkLayer_ommx_opacity_micromap.json.in
               ${CMAKE_CURRENT_BINARY_DIR}/install/VkLayer_ommx_opacity_micromap.json @ONLY)
if(OMMX_INSTALL)
  install(TARGETS VkLayer_ommx_opacity_micromap LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/install/VkLayer_ommx_opacity_micromap.json
          DESTINATION ${CMAKE_INSTALL_DATAROOTDIR}/vulkan/explicit_layer.d)
endif()
