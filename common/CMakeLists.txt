desac_library(desac_common
  SOURCES stats.cc env_spec.cc durable_file.cc
  DEPS absl::status absl::statusor fmt::fmt)

# The commit and dirty flag, refreshed at every build (cmake/build_info.cmake).
set(build_info_cc ${CMAKE_CURRENT_BINARY_DIR}/build_info.cc)
add_custom_target(desac_build_info_source
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DTEMPLATE=${CMAKE_CURRENT_SOURCE_DIR}/build_info.cc.in
          -DOUTPUT=${build_info_cc} -P ${PROJECT_SOURCE_DIR}/cmake/build_info.cmake
  BYPRODUCTS ${build_info_cc}
  COMMENT "Recording the commit")
desac_library(desac_build_info SOURCES ${build_info_cc})
add_dependencies(desac_build_info desac_build_info_source)
