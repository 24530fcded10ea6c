cmake_minimum_required(VERSION 3.25)
project(bvhkit VERSION 0.1.0 LANGUAGES C CXX)

# As a subproject (add_subdirectory) bvhkit leaves the parent's build type and output folders alone and
# builds no tests unless asked; as the top-level project it defaults to Release with tools in build/bin.
if(PROJECT_IS_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # so a shared library or a language binding can link bvhkit
if(PROJECT_IS_TOP_LEVEL)
  set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()
include(GNUInstallDirs)

option(BVHKIT_BUILD_TESTS "Build the GoogleTest suites" ${PROJECT_IS_TOP_LEVEL})
option(BVHKIT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(BVHKIT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
set(BVHKIT_SCENE_DIR "${PROJECT_SOURCE_DIR}/../shared/scenes" CACHE PATH
    "Default folder of the shared .glb scenes (BVHKIT_SCENES overrides it at run time)")

find_package(OpenCL REQUIRED)
find_package(glm REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(PNG REQUIRED)
find_package(embree 3 REQUIRED)

add_subdirectory(lib)
add_subdirectory(scenes)
add_subdirectory(tools)
if(BVHKIT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
