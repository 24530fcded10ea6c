cmake_minimum_required(VERSION 3.25)
project(bvhkit VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
include(GNUInstallDirs)

option(BVHKIT_BUILD_TESTS "Build the GoogleTest suites" ON)
set(BVHKIT_SCENE_DIR "${CMAKE_SOURCE_DIR}/../shared/scenes" CACHE PATH
    "Default folder of the shared .glb scenes (BVHKIT_SCENES overrides it at run time)")

find_package(OpenCL REQUIRED)
find_package(glm REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(embree 3 REQUIRED)

add_subdirectory(lib)
add_subdirectory(scenes)
add_subdirectory(tools)
if(BVHKIT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
