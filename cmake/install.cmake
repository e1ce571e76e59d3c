# Install rules and the CMake package: find_package(ommx CONFIG) gives
# ommx::shaders (the GLSL module and the shader ABI headers), ommx::core,
# ommx::passes, ommx::glslc, ommx::runtime and ommx::assets.
include(CMakePackageConfigHelpers)

install(TARGETS ommx_shaders ommx_core ommx_passes ommx_glslc ommx_runtime ommx_assets
        EXPORT ommxTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
foreach(lib core passes glslc runtime assets)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${lib}/include/ommx DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()
# The GLSL module and the #define-only ABI headers sit beside the C++ headers:
# shaders and C++ both use -I<prefix>/include and "ommx/...".
install(DIRECTORY ${OMMX_GLSL_DIR}/ommx DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.glsl" PATTERN "*.h")

if(OMMX_BUILD_TOOLS)
  install(TARGETS ommx-opt ommx-glslc ommx-bake ommx-trace RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

set(OMMX_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/ommx)
install(EXPORT ommxTargets NAMESPACE ommx:: DESTINATION ${OMMX_CMAKE_INSTALL_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/ommxConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/ommxConfig.cmake
                              INSTALL_DESTINATION ${OMMX_CMAKE_INSTALL_DIR}
                              PATH_VARS CMAKE_INSTALL_INCLUDEDIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/ommxConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/ommxConfig.cmake ${PROJECT_BINARY_DIR}/ommxConfigVersion.cmake
        DESTINATION ${OMMX_CMAKE_INSTALL_DIR})
