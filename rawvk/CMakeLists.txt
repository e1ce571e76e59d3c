# rawvk: the few Vulkan chores of an ordinary application (instance and device
# with VK_EXT_opacity_micromap, buffers, micromap and acceleration-structure
# builds, a compute pipeline), written against the Vulkan API alone. It
# includes no ommx header and links no ommx library: what uses it behaves
# like a user's program, so the ommx layer is the only ommx code involved.
add_library(rawvk STATIC src/basics.cpp src/error.cpp src/layer_path.cpp src/device.cpp src/acceleration.cpp
                         src/compute.cpp src/descriptor_set.cpp src/image.cpp src/program.cpp
                         src/tracing.cpp)
target_include_directories(rawvk PUBLIC include)
target_link_libraries(rawvk PUBLIC Vulkan::Vulkan)
# The install location the layer's manifest goes to (cmake/install.cmake,
# layer/CMakeLists.txt), searched after the executable's own neighbourhood.
target_compile_definitions(rawvk PRIVATE
  RAWVK_INSTALL_LAYER_DIR="${CMAKE_INSTALL_FULL_DATAROOTDIR}/vulkan/explicit_layer.d")
