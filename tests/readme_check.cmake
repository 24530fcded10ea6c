# Fails when README.md does not contain tests/readme_example.cpp verbatim (so the README's example compiles).
file(READ "${SOURCE_DIR}/README.md" readme)
file(READ "${SOURCE_DIR}/tests/readme_example.cpp" example)
string(FIND "${readme}" "${example}" at)
if(at EQUAL -1)
  message(FATAL_ERROR "README.md does not contain tests/readme_example.cpp verbatim: update the README's API example")
endif()
