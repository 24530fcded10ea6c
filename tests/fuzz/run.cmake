# Builds the fuzz targets with clang into WORK_DIR and runs each for SECONDS on a copy of its seed corpus.
# A crash, a sanitizer report or a leak fails the test; what the fuzzer found is kept in WORK_DIR.
find_program(CLANGXX NAMES clang++ clang++-14 REQUIRED)
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR} -DCMAKE_CXX_COMPILER=${CLANGXX}
                        -DBVHKIT_VERSION_INCLUDE=${VERSION_INCLUDE} -DCMAKE_BUILD_TYPE=RelWithDebInfo
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "configuring the fuzz targets failed")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK_DIR} -j2 RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "building the fuzz targets failed:\n${out}${err}")
endif()
foreach(target gltf bvh rays)
  set(corpus ${WORK_DIR}/corpus_${target})
  file(REMOVE_RECURSE ${corpus})
  file(COPY ${SOURCE_DIR}/corpus/${target}/ DESTINATION ${corpus})
  # The glTF target also starts from the conformance set's small self-contained files (sparse accessors,
  # morph targets, skins, quantized positions, strips and fans), read in place, not copied into the repo.
  if(target STREQUAL "gltf" AND CONFORMANCE_DIR AND IS_DIRECTORY ${CONFORMANCE_DIR})
    file(GLOB seeds ${CONFORMANCE_DIR}/*.gltf ${CONFORMANCE_DIR}/derived/*.gltf)
    foreach(seed ${seeds})
      file(SIZE ${seed} size)
      if(size LESS 16384)
        file(COPY ${seed} DESTINATION ${corpus})
      endif()
    endforeach()
  endif()
  execute_process(COMMAND ${WORK_DIR}/fuzz_${target} -max_total_time=${SECONDS} -timeout=10 -rss_limit_mb=2048
                          -artifact_prefix=${WORK_DIR}/crash_${target}_ ${corpus}
                  WORKING_DIRECTORY ${WORK_DIR} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  string(REGEX MATCH "Done [0-9]+ runs[^\n]*" summary "${err}")
  message("fuzz_${target}: ${summary}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "fuzz_${target} found a problem:\n${err}")
  endif()
endforeach()
