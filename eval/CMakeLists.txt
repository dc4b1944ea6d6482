desac_library(desac_eval
  SOURCES evaluation.cc figures.cc
  DEPS desac_model desac_env desac_common nlohmann_json::nlohmann_json absl::status absl::statusor fmt::fmt
       Threads::Threads)
