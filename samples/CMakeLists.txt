ommx_embed_shader(foliage_h shaders/foliage.comp kFoliageSpv)
add_executable(ommx-demo ommx_demo.cpp ${foliage_h})
target_include_directories(ommx-demo PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders /usr/include/stb)
target_link_libraries(ommx-demo PRIVATE ommx_vkutil ommx_passes ommx_assets stb)
