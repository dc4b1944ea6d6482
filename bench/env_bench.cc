// Environment steps per second on one core: one RadarEnv, and VecEnv at K envs.
// Run: build/bin/desac_bench_env (docs/BENCHMARKS.md has the numbers).
#include <vector>

#include "benchmark/benchmark.h"
#include "common/random.h"
#include "env/radar_env.h"
#include "env/vec_env.h"

namespace desac::env {
namespace {

// Small random turns, so episodes run their usual length and end in every way.
std::vector<float> RandomActions(int64_t n) {
  common::Random random(1);
  std::vector<float> actions(n);
  for (float& a : actions) a = random.Uniform(-1.0f, 1.0f);
  return actions;
}

void BM_RadarEnvStep(benchmark::State& state) {
  RadarEnv env = *RadarEnv::Create(RadarEnvOptions{}, 1);
  env.Reset();
  const std::vector<float> actions = RandomActions(4096);
  size_t i = 0;
  for (auto _ : state) {
    const StepResult r = env.Step(actions[i++ & 4095]);
    if (r.done()) env.Reset();
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RadarEnvStep);

void BM_VecEnvStep(benchmark::State& state) {
  const int64_t k = state.range(0);
  VecEnv vec = *VecEnv::Create(RadarEnvOptions{}, k, 1);
  constexpr int kActionRows = 64;
  const std::vector<float> actions = RandomActions(k * kActionRows);
  int64_t row = 0;
  for (auto _ : state) {
    vec.Step(&actions[(row++ % kActionRows) * k]);
    benchmark::DoNotOptimize(vec.observations());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * k);
}
BENCHMARK(BM_VecEnvStep)->Arg(64)->Arg(1024);

}  // namespace
}  // namespace desac::env

BENCHMARK_MAIN();
