// Milliseconds per learner update for SAC and DESAC, N critics on W worker
// threads, at ALGORITHM.md's defaults (B = 256, K = K' = 32, E = H = 64).
// Run: build/bin/desac_bench_learner (docs/BENCHMARKS.md has the numbers).
#include "benchmark/benchmark.h"
#include "common/random.h"
#include "learner/learner.h"

namespace desac::learner {
namespace {

replay::Transitions RandomBatch(int64_t n, uint64_t seed) {
  common::Random r(seed);
  replay::Transitions t;
  for (int64_t i = 0; i < n; ++i) {
    float obs[kObservationSize], next[kObservationSize];
    for (int k = 0; k < kObservationSize; ++k) {
      obs[k] = r.Uniform(-1, 1);
      next[k] = r.Uniform(-1, 1);
    }
    t.Append(obs, r.Uniform(-1, 1), r.Uniform(0, 0.05f), next, r.Uniform() < 0.01f, 0);
  }
  return t;
}

void BM_Update(benchmark::State& state) {
  LearnerOptions o;
  o.network.algo = state.range(0) == 0 ? model::Algo::kSac : model::Algo::kDesac;
  o.network.critics = static_cast<int>(state.range(1));
  o.workers = static_cast<int>(state.range(2));
  std::unique_ptr<Learner> learner = *Learner::Create(o);
  const replay::Transitions batch = RandomBatch(o.batch_size, 7);
  for (int i = 0; i < 3; ++i) (void)learner->Update(batch);  // warm-up: allocations, Adam state
  for (auto _ : state) benchmark::DoNotOptimize(learner->Update(batch));
  state.SetLabel(state.range(0) == 0 ? "sac" : "desac");
}
BENCHMARK(BM_Update)
    ->ArgNames({"desac", "N", "W"})
    ->ArgsProduct({{0, 1}, {2, 5, 10}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace desac::learner

BENCHMARK_MAIN();
