# The only library besides learner/ that compiles against torch; torch is
# linked privately, so nothing that uses Agent parses torch headers.
desac_library(desac_model
  SOURCES model_options.cc networks.cc agent.cc
  DEPS desac_common absl::status absl::statusor fmt::fmt)
target_link_libraries(desac_model PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
