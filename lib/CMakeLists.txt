file(GLOB_RECURSE BVHKIT_KERNEL_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernels/*.cl ${PROJECT_SOURCE_DIR}/kernels/*.h)
set(BVHKIT_EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/kernel_sources.cpp)
add_custom_command(
  OUTPUT ${BVHKIT_EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${PROJECT_SOURCE_DIR}/kernels
          -DSHARED_HEADER=${PROJECT_SOURCE_DIR}/include/bvhkit/types.h -DOUTPUT=${BVHKIT_EMBEDDED}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_kernels.cmake
  DEPENDS ${BVHKIT_KERNEL_FILES} ${PROJECT_SOURCE_DIR}/include/bvhkit/types.h ${CMAKE_CURRENT_SOURCE_DIR}/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernel sources")

# The commit the library is built from, checked at every build (the file changes only with the commit).
set(BVHKIT_COMMIT_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/source_commit.cpp)
add_custom_target(bvhkit_source_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${BVHKIT_COMMIT_SOURCE}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/source_commit.cmake
  BYPRODUCTS ${BVHKIT_COMMIT_SOURCE}
  COMMENT "Recording the source commit")

add_library(bvhkit STATIC
  context.cpp scene.cpp gltf.cpp obj.cpp ply.cpp mesh_buffer.cpp bvh.cpp bvh_stats.cpp cost.cpp validate.cpp io.cpp parse.cpp plan.cpp
  algorithms/scan.cpp algorithms/radix_sort.cpp
  builders/build.cpp builders/methods.cpp builders/prbvh.cpp builders/primitives.cpp builders/lbvh.cpp builders/hlbvh.cpp builders/atrbvh.cpp builders/ploc.cpp builders/hploc.cpp builders/sah.cpp builders/sbvh.cpp builders/collapse_leaves.cpp
  collapse/collapse.cpp refit/refit.cpp trace/tracer.cpp render/render.cpp rays.cpp
  ${BVHKIT_EMBEDDED} ${BVHKIT_COMMIT_SOURCE})
add_dependencies(bvhkit bvhkit_source_commit)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/version.hpp.in ${PROJECT_BINARY_DIR}/include/bvhkit/version.hpp @ONLY)
target_include_directories(bvhkit
  PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
         $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(bvhkit PRIVATE BVHKIT_DEFAULT_SCENE_DIR="${BVHKIT_SCENE_DIR}")
target_link_libraries(bvhkit PUBLIC OpenCL::OpenCL PRIVATE glm::glm TinyGLTF::TinyGLTF tinyobjloader::tinyobjloader)
target_compile_options(bvhkit PRIVATE -Wall -Wextra)

# Install: the static library (kernels embedded), the public headers and a CMake package, so that
# find_package(bvhkit) gives the imported target bvhkit::bvhkit with its dependencies.
include(CMakePackageConfigHelpers)
install(TARGETS bvhkit EXPORT bvhkitTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/bvhkit ${PROJECT_BINARY_DIR}/include/bvhkit
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT bvhkitTargets NAMESPACE bvhkit:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bvhkit)
configure_package_config_file(${CMAKE_CURRENT_SOURCE_DIR}/bvhkitConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/bvhkitConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bvhkit)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/bvhkitConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bvhkitConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/bvhkitConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bvhkit)
add_library(bvhkit::bvhkit ALIAS bvhkit)
