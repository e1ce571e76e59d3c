ommx_embed_shader(demo_trace_h shaders/demo_trace.comp kDemoTraceSpv)
add_executable(ommx-demo ommx_demo.cpp ${demo_trace_h})
target_include_directories(ommx-demo PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/shaders)
target_link_libraries(ommx-demo PRIVATE ommx_vk)
