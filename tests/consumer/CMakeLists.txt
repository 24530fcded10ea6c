# A program of a bvhkit user: a separate project that finds the installed bvhkit with find_package.
cmake_minimum_required(VERSION 3.25)
project(bvhkit_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(bvhkit 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE bvhkit::bvhkit)
