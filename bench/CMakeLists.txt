add_executable(desac_bench_env env_bench.cc)
target_link_libraries(desac_bench_env PRIVATE desac_env benchmark::benchmark desac_warnings)
