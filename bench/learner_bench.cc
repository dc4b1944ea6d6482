// Milliseconds per learner update for SAC and DESAC, N critics on W worker
// threads, at ALGORITHM.md's defaults (B = 256, K = K' = 32, E = H = 64).
// W = 0 is the serial baseline (one worker, one intra-op thread); K = 16 rows
// are the fast preset's quantile counts.
// Run: build/bin/desac_bench_learner (docs/BENCHMARKS.md has the numbers).
#include <algorithm>

#include "benchmark/benchmark.h"
#include "learner/learner.h"
#include "tests/support/random_transitions.h"

namespace desac::learner {
namespace {


// Multiply-add FLOPs (2 per MAC) of one update's matrix products, the bulk of
// its arithmetic. A forward pass costs F; training a critic costs about 3F
// (forward, input and weight gradients); the actor's step through a critic
// costs about 2F (no weight gradients); the target pass costs F.
double UpdateGflops(const LearnerOptions& o) {
  const double b = o.batch_size, h = o.network.hidden, in = kObservationSize + kActionSize;
  const double trunk = b * (in * h + (o.network.layers - 1) * h * h);
  auto critic_forward = [&](double quantiles) {
    if (o.network.algo == model::Algo::kSac) return 2.0 * (trunk + b * h);
    const double rows = b * quantiles;
    return 2.0 * (trunk + rows * (o.network.embedding * h + h * h + h));
  };
  const double per_critic =
      critic_forward(o.target_quantiles) + 3.0 * critic_forward(o.quantiles) + 2.0 * critic_forward(o.quantiles);
  const double actor = 2.0 * b * (kObservationSize * h + (o.network.layers - 1) * h * h + 2 * h);
  return (o.network.critics * per_critic + 5.0 * actor) / 1e9;
}

void BM_Update(benchmark::State& state) {
  LearnerOptions o;
  o.network.algo = state.range(0) == 0 ? model::Algo::kSac : model::Algo::kDesac;
  o.network.critics = static_cast<int>(state.range(1));
  o.workers = std::max<int>(1, static_cast<int>(state.range(2)));
  if (state.range(2) == 0) o.intra_op_threads = 1;
  o.quantiles = o.target_quantiles = static_cast<int>(state.range(3));
  std::unique_ptr<Learner> learner = *Learner::Create(o);
  const replay::Transitions batch = testing::RandomTransitions(o.batch_size, 7);
  for (int i = 0; i < 3; ++i) (void)learner->Update(batch);  // warm-up: allocations, Adam state
  for (auto _ : state) benchmark::DoNotOptimize(learner->Update(batch));
  state.SetLabel(state.range(0) == 0 ? "sac" : "desac");
  const double gflops = UpdateGflops(o);
  state.counters["GFLOP"] = gflops;
  state.counters["GFLOP/s"] = benchmark::Counter(gflops * state.iterations(), benchmark::Counter::kIsRate);
}
// W = 0 is the serial baseline: one worker and one intra-op thread.
BENCHMARK(BM_Update)
    ->ArgNames({"desac", "N", "W", "K"})
    ->ArgsProduct({{0, 1}, {2, 5, 10}, {0, 1, 2}, {32}})
    ->Args({1, 2, 0, 16})  // the fast preset's K = K' = 16
    ->Args({1, 2, 2, 16})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace desac::learner

BENCHMARK_MAIN();
