desac_library(desac_job
  SOURCES policy_board.cc in_process_actor.cc train_options.cc train_status.cc periodic_eval.cc run_state.cc dashboard_figures.cc
          run_files.cc run_counters.cc trainer.cc
  DEPS desac_learner desac_actor desac_eval desac_replay desac_env desac_common desac_build_info nlohmann_json::nlohmann_json
       absl::status absl::statusor absl::synchronization fmt::fmt spdlog::spdlog Threads::Threads)
