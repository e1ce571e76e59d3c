# A consumer of an installed ommx: find_package(ommx CONFIG) from a prefix.
cmake_minimum_required(VERSION 3.25)
project(ommx_find_package_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(ommx 0.2 CONFIG REQUIRED)
add_executable(consumer ../consumer/consumer.cpp)
target_link_libraries(consumer PRIVATE ommx::core ommx::passes)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)
add_custom_target(check_glsl ALL
  COMMAND ${GLSLANG_VALIDATOR} -V -I${ommx_GLSL_INCLUDE_DIR} -o check.spv
          ${CMAKE_CURRENT_SOURCE_DIR}/../consumer/check.comp
  VERBATIM)
