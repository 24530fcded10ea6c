add_library(bvhkit_cli STATIC common/cli.cpp common/timing.cpp)
target_link_libraries(bvhkit_cli PUBLIC bvhkit bvhkit_scenes)

# Embree as the reference the tools and tests compare against (not a dependency of the library).
add_library(bvhkit_embree STATIC embree/embree_reference.cpp embree/embree_trace.cpp)
target_link_libraries(bvhkit_embree PUBLIC bvhkit embree)
target_include_directories(bvhkit_embree PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/embree)

add_executable(bvh-build bvh-build/main.cpp)
target_link_libraries(bvh-build PRIVATE bvhkit_cli bvhkit_embree)

add_executable(bvh-trace bvh-trace/main.cpp bvh-trace/image.cpp)
target_link_libraries(bvh-trace PRIVATE bvhkit_cli bvhkit_embree OpenEXR::OpenEXR PNG::PNG)

# The comparison as one command; its arithmetic in a library of its own so the tests can check it.
add_library(bvhkit_report STATIC bvh-report/report.cpp bvh-report/plots.cpp)
target_include_directories(bvhkit_report PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/bvh-report)
target_link_libraries(bvhkit_report PUBLIC bvhkit bvhkit_cli)
add_executable(bvh-report bvh-report/main.cpp bvh-report/scaling.cpp)
target_link_libraries(bvh-report PRIVATE bvhkit_cli bvhkit_embree bvhkit_report)

add_executable(bvh-collapse bvh-collapse/main.cpp)
target_link_libraries(bvh-collapse PRIVATE bvhkit_cli)

# cmake --install puts the four tools next to the library (bin/), the kernels embedded in them.
install(TARGETS bvh-build bvh-trace bvh-collapse bvh-report RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
