ommx_embed_shader(foliage_h shaders/foliage.comp kFoliageSpv)
# --pipeline: the same renderer as a ray tracing pipeline.
set(foliage_rt_headers)
foreach(stage IN ITEMS "rgen;Raygen" "rmiss;Miss" "rchit;ClosestHit" "rahit;AnyHit")
  list(GET stage 0 ext)
  list(GET stage 1 name)
  ommx_embed_shader(header shaders/foliage.${ext} kFoliage${name}Spv)
  list(APPEND foliage_rt_headers ${header})
endforeach()
add_executable(ommx-demo ommx_demo.cpp foliage_export.cpp ${foliage_h} ${foliage_rt_headers})
target_include_directories(ommx-demo PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders /usr/include/stb)
target_link_libraries(ommx-demo PRIVATE ommx_vkutil ommx_passes ommx_assets stb)

# foliage-ext: the same frame from a program that knows only Vulkan and
# VK_EXT_opacity_micromap. No ommx include directory and no ommx library:
# rawvk is Vulkan alone. Its shader is the demo's GLSL, compiled by glslang.
ommx_embed_shader(foliage_sample_h shaders/foliage.comp kFoliageSampleSpv)
add_executable(foliage-ext foliage_ext/main.cpp foliage_ext/scene_file.cpp ${foliage_sample_h})
target_include_directories(foliage-ext PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders /usr/include/stb)
target_link_libraries(foliage-ext PRIVATE rawvk stb)
# It finds the layer in the build tree (bin/../layer): build it too.
add_dependencies(foliage-ext VkLayer_ommx_opacity_micromap)
