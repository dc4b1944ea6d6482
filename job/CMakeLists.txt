# The options and the status of a job, without LibTorch (`desac replay --preset`, `desac status`).
desac_library(desac_job_options
  SOURCES train_options.cc train_status.cc
  DEPS desac_learner_options desac_actor desac_replay desac_env desac_common nlohmann_json::nlohmann_json absl::status
       absl::statusor fmt::fmt)

desac_library(desac_job
  SOURCES policy_board.cc in_process_actor.cc periodic_eval.cc run_state.cc dashboard_figures.cc run_files.cc
          run_counters.cc trainer.cc
  DEPS desac_job_options desac_learner desac_actor desac_eval desac_replay desac_env desac_common desac_build_info nlohmann_json::nlohmann_json
       absl::status absl::statusor absl::synchronization fmt::fmt spdlog::spdlog Threads::Threads)
