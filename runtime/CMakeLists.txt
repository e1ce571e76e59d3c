# ommx_core: the micromap rules on the host (no Vulkan device needed).
add_library(ommx_core STATIC
  src/bird_curve.cpp
  src/micromap.cpp
  src/opacity_rules.cpp
  src/scene_tables.cpp
  src/reference.cpp
  src/bake.cpp)
target_include_directories(ommx_core PUBLIC include ${OMMX_GLSL_DIR})
target_link_libraries(ommx_core PUBLIC Vulkan::Headers)

# ommx_vk: a small Vulkan device + compute + acceleration-structure helper
# for the tests, samples and tools.
add_library(ommx_vk STATIC
  src/vk/context.cpp
  src/vk/acceleration_structure.cpp
  src/vk/compute.cpp
  src/vk/sampled_image.cpp
  src/vk/table_buffer.cpp)
target_include_directories(ommx_vk PUBLIC include)
target_link_libraries(ommx_vk PUBLIC ommx_core Vulkan::Vulkan)
target_compile_definitions(ommx_vk PRIVATE OMMX_LAVAPIPE_ICD="${OMMX_LAVAPIPE_ICD}")
