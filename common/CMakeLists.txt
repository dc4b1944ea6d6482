desac_library(desac_common
  SOURCES stats.cc env_spec.cc durable_file.cc
  DEPS absl::status absl::statusor fmt::fmt)
