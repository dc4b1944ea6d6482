# The Python package `desac` (pybind11, python/desac): built where Python's
# headers, pybind11 and NumPy exist (Debian python3-dev, pybind11-dev,
# python3-numpy; scripts/install-deps.sh installs them), into build/python,
# so that `PYTHONPATH=build/python python3 -c "import desac"` works.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  # Debian's interpreter, the one python3-numpy and python3-pybind11 serve.
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
if(Python3_FOUND)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG QUIET)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import numpy" RESULT_VARIABLE numpy_missing OUTPUT_QUIET ERROR_QUIET)
endif()
if(NOT Python3_FOUND OR NOT pybind11_FOUND OR numpy_missing)
  message(STATUS "Python package desac: off (needs python3-dev, pybind11-dev and python3-numpy)")
  return()
endif()
message(STATUS "Python package desac: on (${Python3_EXECUTABLE})")

set(package_dir ${CMAKE_BINARY_DIR}/python/desac)
pybind11_add_module(desac_python MODULE NO_EXTRAS core_module.cc)
set_target_properties(desac_python PROPERTIES OUTPUT_NAME _core LIBRARY_OUTPUT_DIRECTORY ${package_dir})
target_include_directories(desac_python PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(desac_python PRIVATE desac_env desac_model desac_rpc fmt::fmt nlohmann_json::nlohmann_json
                                           desac_warnings)
configure_file(desac/__init__.py ${package_dir}/__init__.py COPYONLY)
configure_file(desac/actor.py ${package_dir}/actor.py COPYONLY)

# cmake --install build --component python [--prefix /usr/local]: PREFIX/lib/python3/dist-packages/desac,
# on Debian's sys.path for /usr/local.
set(DESAC_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING "Where `cmake --install` puts the desac package")
install(DIRECTORY ${package_dir} DESTINATION ${DESAC_PYTHON_INSTALL_DIR} COMPONENT python)

if(DESAC_BUILD_TESTS)
  add_test(NAME Python.desac COMMAND ${Python3_EXECUTABLE} -m unittest discover -v -s ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(Python.desac PROPERTIES LABELS unit TIMEOUT 600 ENVIRONMENT
      "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DESAC_BIN=$<TARGET_FILE:desac>;DESAC_SOURCE=${PROJECT_SOURCE_DIR}")
endif()
