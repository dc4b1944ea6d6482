desac_library(desac_common
  SOURCES stats.cc
  DEPS absl::status absl::statusor)
