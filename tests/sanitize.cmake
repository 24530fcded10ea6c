# Builds the library and the unit tests with AddressSanitizer + UndefinedBehaviorSanitizer (BVHKIT_SANITIZE)
# in WORK_DIR and runs them; any sanitizer report fails the test.
# -O1 -g1 (line tables for the reports' stack traces), as the sanitizers' documentation advises: on 2 cores it
# builds in half the time of -O2 -g (3.7 against about 8 minutes), and the tests take about as long.
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR} -DBVHKIT_SANITIZE=ON
                        -DCMAKE_BUILD_TYPE=None "-DCMAKE_CXX_FLAGS=-O1 -g1" -DBVHKIT_SCENE_DIR=${SCENE_DIR}
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "configuring the sanitizer build failed")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK_DIR} -j2 --target unit_tests
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "building the sanitizer build failed:\n${out}${err}")
endif()
# use_tls=0: Debian 12's LeakSanitizer misreads a dlopen'ed library's dynamic TLS block and crashes at exit
# ("Tracer caught signal 11") once the tests have passed; without TLS scanning, glibc's own TLS-held blocks
# are suppressed by name (lsan.supp). Leaving out roots can only add reports: no leak but those three
# glibc allocations is hidden.
execute_process(COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=1:halt_on_error=1
                        LSAN_OPTIONS=use_tls=0:suppressions=${SOURCE_DIR}/tests/lsan.supp
                        UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 ${WORK_DIR}/bin/unit_tests --gtest_brief=1
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
string(REGEX MATCH "\\[  PASSED  \\][^\n]*" summary "${out}")
message("sanitized unit tests: ${summary}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the sanitized unit tests failed:\n${out}${err}")
endif()
