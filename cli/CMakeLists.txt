add_executable(desac main.cc signals.cc env_command.cc train_command.cc eval_command.cc
                     plot_command.cc export_command.cc compare_command.cc
                     replay_command.cc learner_command.cc actor_command.cc status_command.cc
                     training_flags.cc logging.cc)
target_link_libraries(desac PRIVATE desac_job desac_eval desac_learner desac_rpc desac_env desac_proto spdlog::spdlog CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt
                                    desac_warnings)
target_include_directories(desac PRIVATE ${PROJECT_SOURCE_DIR})
