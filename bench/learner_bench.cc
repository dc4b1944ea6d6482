// Milliseconds per learner update for SAC and DESAC, N critics on W worker
// threads, at ALGORITHM.md's defaults (B = 256, K = K' = 32, E = H = 64), with
// GFLOP/s and the share of this machine's measured FP32 peak on W threads
// (bench/peak.h). W = 1 is the serial run (one worker, one torch thread);
// ref = 1 runs DESAC's critics on the LibTorch graph (the baseline the fused
// head replaced) in the same run; K = 16 rows are the fast preset's.
// Run: build/bin/desac_bench_learner (docs/BENCHMARKS.md has the numbers).
#include <algorithm>
#include <string>

#include "bench/peak.h"
#include "benchmark/benchmark.h"
#include "learner/learner.h"
#include "model/iqn_head.h"
#include "tests/support/random_transitions.h"

namespace desac::learner {
namespace {

// Multiply-add FLOPs (2 per MAC) of the matrix products an update needs. A
// critic's forward pass costs F; its training step 2.5 F (forward, then the
// gradients of the output, merge and embedding weights and of the merge
// layer's input; the cosine features need none); the actor's step through a
// critic 1.5 F (forward and the input gradient only); the target pass F.
double UpdateGflops(const LearnerOptions& o) {
  const double b = o.batch_size, h = o.network.hidden, in = o.network.observation_size + o.network.action_size;
  const double trunk = b * (in * h + (o.network.layers - 1) * h * h);
  auto critic_forward = [&](double quantiles) {
    if (o.network.algo == model::Algo::kSac) return 2.0 * (trunk + b * h);
    const double rows = b * quantiles;
    return 2.0 * (trunk + rows * (o.network.embedding * h + h * h + h));
  };
  const double per_critic =
      critic_forward(o.target_quantiles) + 2.5 * critic_forward(o.quantiles) + 1.5 * critic_forward(o.quantiles);
  const double actor = 2.0 * b * (o.network.observation_size * h + (o.network.layers - 1) * h * h + 2 * h);
  return (o.network.critics * per_critic + 5.0 * actor) / 1e9;
}

double PeakGflops(int threads) {
  static const double one = bench::MeasurePeakGflops(bench::PeakKind::kFp32Fma, 1);
  static const double two = bench::MeasurePeakGflops(bench::PeakKind::kFp32Fma, 2);
  return threads <= 1 ? one : two;
}

void BM_Update(benchmark::State& state) {
  LearnerOptions o;
  o.network.observation_size = testing::TestSpec().observation_size;
  o.network.action_size = testing::TestSpec().action_size;
  o.network.algo = state.range(0) == 0 ? model::Algo::kSac : model::Algo::kDesac;
  o.network.critics = static_cast<int>(state.range(1));
  o.workers = static_cast<int>(state.range(2));
  o.quantiles = o.target_quantiles = static_cast<int>(state.range(3));
  o.reference_critic = state.range(4) == 1;
  std::unique_ptr<Learner> learner = *Learner::Create(o);
  const replay::Transitions batch = testing::RandomTransitions(o.batch_size, 7);
  for (int i = 0; i < 3; ++i) (void)learner->Update(batch);  // warm-up: allocations, Adam state
  for (auto _ : state) benchmark::DoNotOptimize(learner->Update(batch));
  state.SetLabel(state.range(0) == 0  ? "sac"
                 : o.reference_critic ? "desac reference"
                                      : std::string("desac fused, ") + model::KernelIsaName(model::BestKernelIsa()));
  const double gflops = UpdateGflops(o);
  state.counters["GFLOP"] = gflops;
  state.counters["GFLOP/s"] = benchmark::Counter(gflops * state.iterations(), benchmark::Counter::kIsRate);
  const double peak = PeakGflops(o.workers);
  if (peak > 0) {
    state.counters["peak%"] =
        benchmark::Counter(100.0 * gflops * state.iterations() / peak, benchmark::Counter::kIsRate);
  }
}
BENCHMARK(BM_Update)
    ->ArgNames({"desac", "N", "W", "K", "ref"})
    ->ArgsProduct({{0}, {2, 5, 10}, {1, 2}, {32}, {0}})     // SAC
    ->ArgsProduct({{1}, {2, 5, 10}, {1, 2}, {32}, {0, 1}})  // DESAC: fused, reference
    ->ArgsProduct({{1}, {2}, {1, 2}, {16}, {0, 1}})         // the fast preset's K = K' = 16
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// DESAC's intrinsic terms at (s', a') from the target critics (sa = 0, the
// default) against (s, a) from the online critics (sa = 1: one more forward
// pass per critic), W = 1, in the same run.
void BM_UpdateIntrinsicAt(benchmark::State& state) {
  LearnerOptions o;
  o.network.observation_size = testing::TestSpec().observation_size;
  o.network.action_size = testing::TestSpec().action_size;
  o.network.critics = static_cast<int>(state.range(0));
  o.workers = 1;
  o.quantiles = o.target_quantiles = static_cast<int>(state.range(1));
  o.intrinsic_at = state.range(2) == 1 ? IntrinsicAt::kCurrent : IntrinsicAt::kNext;
  std::unique_ptr<Learner> learner = *Learner::Create(o);
  const replay::Transitions batch = testing::RandomTransitions(o.batch_size, 7);
  for (int i = 0; i < 3; ++i) (void)learner->Update(batch);
  for (auto _ : state) benchmark::DoNotOptimize(learner->Update(batch));
  state.SetLabel(std::string("intrinsic at ") + std::string(IntrinsicAtName(o.intrinsic_at)));
}
BENCHMARK(BM_UpdateIntrinsicAt)
    ->ArgNames({"N", "K", "sa"})
    ->ArgsProduct({{2}, {16, 32}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace desac::learner

BENCHMARK_MAIN();
