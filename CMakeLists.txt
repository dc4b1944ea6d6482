cmake_minimum_required(VERSION 3.22)
project(desac VERSION 0.1.0 LANGUAGES CXX)

# DESAC: a distributed risk-aware RL training service. One library per folder,
# one executable (build/bin/desac); see README.md and docs/ARCHITECTURE.md.

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The Python module (python/) links the project's static libraries into a shared object.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(DESAC_BUILD_TESTS "Build the GoogleTest suites" ON)
option(DESAC_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(DESAC_WERROR "Treat compiler warnings as errors" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(DesacDependencies)
include(DesacTargets)

add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(env)
add_subdirectory(replay)
add_subdirectory(model)
add_subdirectory(actor)
add_subdirectory(learner)
add_subdirectory(eval)
add_subdirectory(job)
add_subdirectory(rpc)
add_subdirectory(cli)

if(DESAC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DESAC_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
add_subdirectory(python)  # after enable_testing(), which its test needs
