add_executable(desac_bench_env env_bench.cc)
target_link_libraries(desac_bench_env PRIVATE desac_env benchmark::benchmark desac_warnings)

add_executable(desac_bench_learner learner_bench.cc)
target_link_libraries(desac_bench_learner PRIVATE desac_learner benchmark::benchmark desac_warnings)

add_executable(desac_bench_replay replay_bench.cc)
target_link_libraries(desac_bench_replay PRIVATE desac_rpc benchmark::benchmark desac_warnings)

add_executable(desac_bench_peak peak_bench.cc)
target_link_libraries(desac_bench_peak PRIVATE benchmark::benchmark desac_warnings)
target_include_directories(desac_bench_peak PRIVATE ${PROJECT_SOURCE_DIR})

add_executable(desac_bench_policy policy_bench.cc)
target_link_libraries(desac_bench_policy PRIVATE desac_learner desac_eigen_policy benchmark::benchmark desac_warnings)
target_include_directories(desac_bench_policy PRIVATE ${PROJECT_SOURCE_DIR})
