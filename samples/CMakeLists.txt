ommx_embed_shader(foliage_h shaders/foliage.comp kFoliageSpv)
# --pipeline: the same renderer as a ray tracing pipeline.
set(foliage_rt_headers)
foreach(stage IN ITEMS "rgen;Raygen" "rmiss;Miss" "rchit;ClosestHit" "rahit;AnyHit")
  list(GET stage 0 ext)
  list(GET stage 1 name)
  ommx_embed_shader(header shaders/foliage.${ext} kFoliage${name}Spv)
  list(APPEND foliage_rt_headers ${header})
endforeach()
add_executable(ommx-demo ommx_demo.cpp ${foliage_h} ${foliage_rt_headers})
target_include_directories(ommx-demo PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders /usr/include/stb)
target_link_libraries(ommx-demo PRIVATE ommx_vkutil ommx_passes ommx_assets stb)

