# The fuzz targets, a separate project built with clang (libFuzzer + AddressSanitizer + UBSan) from the
# library's host-only sources (loader and file readers: no OpenCL). tests/fuzz/run.cmake builds and runs it.
cmake_minimum_required(VERSION 3.25)
project(bvhkit_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(glm REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(tinyobjloader REQUIRED)
set(root ${CMAKE_CURRENT_SOURCE_DIR}/../..)
add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -g -O1)
add_link_options(-fsanitize=fuzzer,address,undefined)
add_library(host_io STATIC ${root}/lib/scene.cpp ${root}/lib/gltf.cpp ${root}/lib/obj.cpp ${root}/lib/ply.cpp ${root}/lib/io.cpp ${root}/lib/validate.cpp ${root}/lib/cost.cpp
            ${root}/lib/bvh_stats.cpp)
target_include_directories(host_io PUBLIC ${root}/include ${BVHKIT_VERSION_INCLUDE})
target_link_libraries(host_io PUBLIC glm::glm TinyGLTF::TinyGLTF tinyobjloader::tinyobjloader)
foreach(target gltf bvh rays)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE host_io)
endforeach()
