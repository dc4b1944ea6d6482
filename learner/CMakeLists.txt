# The learner's options alone, without LibTorch (the replay's presets need them).
desac_library(desac_learner_options
  SOURCES learner_options.cc
  DEPS desac_model_options desac_common nlohmann_json::nlohmann_json absl::status absl::statusor fmt::fmt)

desac_library(desac_learner
  SOURCES shard_pool.cc learner.cc losses.cc critic_ensemble.cc quantile_ensemble.cc sac_ensemble.cc
  DEPS desac_learner_options desac_model desac_replay desac_env desac_common nlohmann_json::nlohmann_json absl::status absl::synchronization
       absl::statusor fmt::fmt Threads::Threads)
target_link_libraries(desac_learner PRIVATE ${TORCH_LIBRARIES})
