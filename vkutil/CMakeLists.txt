# ommx_vkutil — a small Vulkan device, compute-dispatch, image and
# acceleration-structure helper for the tests, samples and tools. Not part of
# the installed package: applications bring their own device code.
add_library(ommx_vkutil STATIC
  src/context.cpp
  src/acceleration_structure.cpp
  src/compute.cpp
  src/descriptor_sets.cpp
  src/ray_tracing.cpp
  src/sampled_image.cpp)
target_include_directories(ommx_vkutil PUBLIC include)
# rawvk: the Vulkan-alone queries and create-info chores (rawvk/basics.h).
target_link_libraries(ommx_vkutil PUBLIC ommx_runtime Vulkan::Vulkan PRIVATE rawvk)
target_compile_definitions(ommx_vkutil PRIVATE OMMX_LAVAPIPE_ICD="${OMMX_LAVAPIPE_ICD}")
