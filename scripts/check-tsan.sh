#!/usr/bin/env bash
# ThreadSanitizer over the torch-free libraries and their tests: common, env,
# replay (the rate limiter's waiting calls, checkpoints) and actor, built into
# build-tsan/ (RelWithDebInfo, -fsanitize=thread) and run; any report fails.
# LibTorch is not instrumented, so what links it (learner, job, rpc) is left
# out rather than drowned in false reports. About five minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
tests=(desac_common_test desac_env_test desac_replay_test desac_actor_test)
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDESAC_BUILD_BENCHMARKS=OFF \
  -DCMAKE_CXX_FLAGS="-fsanitize=thread" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" >/dev/null
cmake --build build-tsan -j "${DESAC_JOBS:-$(nproc)}" --target "${tests[@]}"
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 ${TSAN_OPTIONS:-}"
for t in "${tests[@]}"; do
  echo "== $t"
  (cd build-tsan && "tests/$t" --gtest_brief=1)
done
echo "check-tsan: no race in ${tests[*]}"
