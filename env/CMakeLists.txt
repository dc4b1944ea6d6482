desac_library(desac_env
  SOURCES radar_env.cc radar_kernel.cc vec_env.cc pendulum_env.cc registry.cc env_file.cc curriculum.cc rollout.cc
  DEPS desac_common absl::status absl::statusor absl::strings fmt::fmt nlohmann_json::nlohmann_json Threads::Threads)
# The step kernel is built once per instruction set (target_clones) and must
# vectorise. None of these flags changes a result: no FMA contraction, so every
# clone and the scalar path compute the same bits; no errno from sqrt and no
# floating-point traps, so GCC may turn selects into branch-free code.
target_compile_options(desac_env PRIVATE -O3 -ffp-contract=off -fno-math-errno -fno-trapping-math)
# ThreadSanitizer cannot run target_clones' ifunc resolver, which the loader
# calls before the sanitizer's runtime starts (scripts/check-tsan.sh); the
# kernel touches only the arrays its one caller hands it.
if(CMAKE_CXX_FLAGS MATCHES "-fsanitize=thread")
  set_source_files_properties(radar_kernel.cc PROPERTIES COMPILE_OPTIONS "-fno-sanitize=thread")
endif()
