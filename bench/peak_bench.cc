// The machine's FP32 FMA and BF16 dot-product peak on 1 and 2 threads: the
// ceiling that docs/BENCHMARKS.md's learner numbers are a share of.
// Run: build/bin/desac_bench_peak
#include <string>

#include "bench/peak.h"
#include "benchmark/benchmark.h"

namespace desac::bench {
namespace {

void BM_Peak(benchmark::State& state) {
  const PeakKind kind = state.range(0) == 0 ? PeakKind::kFp32Fma : PeakKind::kBf16Dot;
  const int threads = static_cast<int>(state.range(1));
  if (!PeakAvailable(kind)) {
    state.SkipWithError(kind == PeakKind::kFp32Fma ? "this CPU lacks AVX2 and FMA" : "this CPU lacks AVX512_BF16");
    return;
  }
  double gflops = 0;
  for (auto _ : state) gflops = MeasurePeakGflops(kind, threads, 0.5);
  state.SetLabel(kind == PeakKind::kFp32Fma ? std::string("fp32 fma, ") + Fp32PeakIsa() : std::string("bf16 dot"));
  state.counters["GFLOP/s"] = gflops;
}
BENCHMARK(BM_Peak)
    ->ArgNames({"bf16", "threads"})
    ->ArgsProduct({{0, 1}, {1, 2}})
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace desac::bench

BENCHMARK_MAIN();
