desac_library(desac_eval
  SOURCES evaluation.cc figures.cc
  DEPS desac_model desac_env desac_common nlohmann_json::nlohmann_json absl::status absl::statusor fmt::fmt
       Threads::Threads)

# A learning-curve study's analysis: statistics over collected JSON, no LibTorch.
desac_library(desac_learning_curves
  SOURCES learning_curves.cc
  DEPS desac_common nlohmann_json::nlohmann_json absl::status absl::statusor fmt::fmt)
