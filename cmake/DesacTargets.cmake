# Helpers that give every target of the project the same settings, per target
# (CMAKE_CXX_FLAGS is never touched).

add_library(desac_warnings INTERFACE)
target_compile_options(desac_warnings INTERFACE -Wall -Wextra $<$<BOOL:${DESAC_WERROR}>:-Werror>)

# desac_library(NAME SOURCES... [DEPS targets...]): one library per folder,
# included as "folder/file.h" from the repository root.
function(desac_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS} PRIVATE desac_warnings)
endfunction()

# desac_test(NAME LABEL SOURCES... [DEPS targets...]): one GoogleTest binary
# (main: tests/support/test_main.cc, a temporary directory per process),
# each of its tests a ctest entry carrying LABEL (unit, integration, learning).
function(desac_test name label)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;DEPS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} desac_test_main desac_warnings)
  # The TSan build (scripts/check-tsan.sh) tells the sanitizer of libabsl's locks.
  if(CMAKE_CXX_FLAGS MATCHES "-fsanitize=thread")
    target_sources(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support/tsan_absl.cc)
    target_link_libraries(${name} PRIVATE absl::synchronization ${CMAKE_DL_LIBS})
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST
                       PROPERTIES LABELS ${label} TIMEOUT ${ARG_TIMEOUT})
endfunction()
