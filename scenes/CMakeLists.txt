add_library(bvhkit_scenes STATIC procedural.cpp)
target_link_libraries(bvhkit_scenes PUBLIC bvhkit)
target_include_directories(bvhkit_scenes PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
