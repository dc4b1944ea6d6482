# What every desac binary shares: the root app, logging, signals, and the
# actor subcommand (also the whole of desac-actor).
add_library(desac_cli_app STATIC app.cc logging.cc signals.cc actor_command.cc)
target_include_directories(desac_cli_app PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(desac_cli_app PUBLIC desac_rpc_actor desac_build_info spdlog::spdlog CLI11::CLI11 fmt::fmt PRIVATE desac_warnings)

# The flags, options and progress lines of `desac train` and `desac learner`.
desac_library(desac_training_flags
  SOURCES training_flags.cc
  DEPS desac_job CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json fmt::fmt)

# `desac replay` and `desac status`: nothing of theirs refers to LibTorch, so
# desac-replay and desac-status, linked --as-needed, do not load it.
desac_library(desac_cli_replay
  SOURCES replay_command.cc
  DEPS desac_cli_app desac_rpc_replay desac_job_options desac_env CLI11::CLI11 spdlog::spdlog fmt::fmt)
desac_library(desac_cli_status
  SOURCES status_command.cc
  DEPS desac_cli_app desac_rpc_replay desac_job_options CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)

add_executable(desac main.cc env_command.cc train_command.cc eval_command.cc
                     plot_command.cc export_command.cc compare_command.cc endpoint_command.cc permutation_command.cc gnuplot.cc
                     learner_command.cc dashboard_command.cc)
target_link_libraries(desac PRIVATE desac_cli_app desac_cli_replay desac_cli_status desac_training_flags desac_job
                                    desac_eval desac_learning_curves desac_learner desac_rpc desac_env desac_proto spdlog::spdlog CLI11::CLI11
                                    nlohmann_json::nlohmann_json fmt::fmt desac_warnings)
target_include_directories(desac PRIVATE ${PROJECT_SOURCE_DIR})

# The actor without LibTorch: --as-needed drops the shared libraries (LibTorch's
# among them) that no object it uses refers to; tests check that it loads none.
add_executable(desac-actor actor_main.cc)
target_link_libraries(desac-actor PRIVATE desac_cli_app desac_warnings)
target_link_options(desac-actor PRIVATE LINKER:--as-needed)

add_executable(desac-replay replay_main.cc)
target_link_libraries(desac-replay PRIVATE desac_cli_replay desac_warnings)
target_link_options(desac-replay PRIVATE LINKER:--as-needed)
add_executable(desac-status status_main.cc)
target_link_libraries(desac-status PRIVATE desac_cli_status desac_warnings)
target_link_options(desac-status PRIVATE LINKER:--as-needed)
