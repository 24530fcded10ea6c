find_package(GTest REQUIRED)

add_library(bvhkit_reference STATIC reference/reference.cpp)
target_link_libraries(bvhkit_reference PUBLIC bvhkit)
target_include_directories(bvhkit_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(bvhkit_reference PRIVATE ${PROJECT_SOURCE_DIR}/kernels)  # shared/clip.h

# One executable per suite, each run as one ctest test (one process: programs compile once, scenes load once).
function(bvhkit_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE bvhkit bvhkit_scenes bvhkit_reference bvhkit_embree GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/lib)
  add_test(NAME ${name} COMMAND ${name} --gtest_brief=1)
endfunction()

bvhkit_test(unit_tests test_context.cpp test_algorithms.cpp test_lbvh_stages.cpp test_clustering_stages.cpp test_atrbvh_stages.cpp test_sah_stages.cpp test_sbvh_stages.cpp test_prbvh_stages.cpp test_plan.cpp test_builders.cpp test_collapse.cpp test_scene.cpp test_conformance.cpp test_formats.cpp test_refit.cpp test_boxes.cpp test_io.cpp)
bvhkit_test(scene_tests test_scenes.cpp)
bvhkit_test(trace_tests test_trace.cpp test_render.cpp)
bvhkit_test(tool_tests test_tools.cpp test_report.cpp)
target_link_libraries(tool_tests PRIVATE bvhkit_report)
bvhkit_test(stress_tests test_stress.cpp)
target_compile_definitions(tool_tests PRIVATE BVHKIT_BIN_DIR="$<TARGET_FILE_DIR:bvh-build>")
add_dependencies(tool_tests bvh-build bvh-collapse bvh-trace bvh-report)

# Portability: every method, collapse, traversal layout, reordering and a tiny render under Oclgrind (memory,
# race and API checks, GPU-like limits), compared with PoCL's results byte for byte (tests/portability).
add_executable(portability_run portability/portability_run.cpp)
target_link_libraries(portability_run PRIVATE bvhkit bvhkit_scenes)
find_program(BVHKIT_OCLGRIND oclgrind)
add_test(NAME portability COMMAND ${CMAKE_COMMAND} -DRUN=$<TARGET_FILE:portability_run> -DOCLGRIND=${BVHKIT_OCLGRIND}
         -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/portability -P ${CMAKE_CURRENT_SOURCE_DIR}/portability/portability.cmake)
set_tests_properties(portability PROPERTIES LABELS portability)

# The README's API example: compiled, run, and checked to be the README's text.
add_executable(readme_example readme_example.cpp)
target_link_libraries(readme_example PRIVATE bvhkit)
add_test(NAME readme_example COMMAND readme_example)
add_test(NAME readme_example_in_readme COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/readme_check.cmake)

# A separate project using the installed library through find_package(bvhkit).
add_test(NAME installed_consumer COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
         -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer
         -DSCENE=${BVHKIT_SCENE_DIR}/stanford_bunny.glb -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)

# bvhkit inside another project (add_subdirectory, configured only), and the library linked into a shared
# library (position-independent code).
add_test(NAME subproject COMMAND ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_SOURCE_DIR}/subproject
         -B ${CMAKE_CURRENT_BINARY_DIR}/subproject -DBVHKIT_SOURCE=${PROJECT_SOURCE_DIR}
         -DBVHKIT_SCENE_DIR=${BVHKIT_SCENE_DIR})
add_library(bvhkit_shared_check SHARED consumer/shared_check.cpp)
target_link_libraries(bvhkit_shared_check PRIVATE bvhkit)

# The fuzz targets (clang, libFuzzer, ASan, UBSan) for the glTF loader, the .bvh reader and the ray file
# reader: built separately and run for a bounded time on their seed corpus.
set(BVHKIT_FUZZ_SECONDS 20 CACHE STRING "Seconds each fuzz target runs in the test suite")
add_test(NAME fuzz COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/fuzz
         -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/fuzz -DVERSION_INCLUDE=${PROJECT_BINARY_DIR}/include
         -DSECONDS=${BVHKIT_FUZZ_SECONDS} -DCONFORMANCE_DIR=${BVHKIT_SCENE_DIR}/../conformance/gltf
         -P ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.cmake)

# The host code and its unit tests under AddressSanitizer + UndefinedBehaviorSanitizer (a second build).
if(NOT BVHKIT_SANITIZE)
  add_test(NAME sanitized_unit_tests COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
           -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/sanitized -DSCENE_DIR=${BVHKIT_SCENE_DIR}
           -P ${CMAKE_CURRENT_SOURCE_DIR}/sanitize.cmake)
endif()
