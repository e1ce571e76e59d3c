# A consumer that vendors ommx: add_subdirectory(<ommx source>) from a parent
# project. Only what the consumer links is built.
cmake_minimum_required(VERSION 3.25)
project(ommx_add_subdirectory_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(OMMX_SOURCE_DIR "" CACHE PATH "the ommx source tree")
add_subdirectory(${OMMX_SOURCE_DIR} ommx EXCLUDE_FROM_ALL)
add_executable(consumer ../consumer/consumer.cpp)
target_link_libraries(consumer PRIVATE ommx::core ommx::passes)
