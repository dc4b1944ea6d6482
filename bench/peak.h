// This machine's arithmetic peak, measured: independent FMA chains (FP32, in
// AVX-512 registers, or AVX2 ones where the CPU has no AVX-512) and,
// where the CPU has avx512_bf16, vdpbf16ps dot-product chains, on 1..T threads
// at once. The learner benchmark divides its GFLOP/s by these.
#pragma once

#include <immintrin.h>

#include <chrono>
#include <thread>
#include <vector>

namespace desac::bench {

// The lanes' sum (GCC 12's _mm512_reduce_add_ps warns from its own header).
__attribute__((target("avx512f"))) inline float Lanes(__m512 v) {
  alignas(64) float lanes[16];
  _mm512_store_ps(lanes, v);
  float s = 0;
  for (float x : lanes) s += x;
  return s;
}

// 12 independent accumulators per thread: enough to cover the FMA latency on
// two pipes (4 cycles x 2 pipes plus slack).
__attribute__((target("avx512f"), noinline)) inline float FmaChains(long iterations) {
  __m512 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm512_set1_ps(1.0f + i * 1e-3f);
  const __m512 a = _mm512_set1_ps(0.999999f), b = _mm512_set1_ps(1e-7f);
  for (long n = 0; n < iterations; ++n) {
    for (int i = 0; i < 12; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
  }
  __m512 sum = acc[0];
  for (int i = 1; i < 12; ++i) sum = _mm512_add_ps(sum, acc[i]);
  return Lanes(sum);
}

// The same in 8-lane AVX2 registers: 12 chains cover 2 pipes x 5 cycles.
__attribute__((target("avx2,fma"), noinline)) inline float FmaChainsAvx2(long iterations) {
  __m256 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm256_set1_ps(1.0f + i * 1e-3f);
  const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-7f);
  for (long n = 0; n < iterations; ++n) {
    for (int i = 0; i < 12; ++i) acc[i] = _mm256_fmadd_ps(acc[i], a, b);
  }
  alignas(32) float lanes[8];
  __m256 sum = acc[0];
  for (int i = 1; i < 12; ++i) sum = _mm256_add_ps(sum, acc[i]);
  _mm256_store_ps(lanes, sum);
  float s = 0;
  for (float x : lanes) s += x;
  return s;
}

// One vdpbf16ps: 16 lanes x 2 products x 2 FLOP = 64 FLOP.
__attribute__((target("avx512f,avx512bf16"), noinline)) inline float Bf16Chains(long iterations) {
  __m512 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm512_set1_ps(i * 1e-3f);
  // bf16 pairs 1.0 and 2^-24, as 32-bit patterns of two halves each.
  const __m512bh a = (__m512bh)_mm512_set1_epi32(0x3f803f80), b = (__m512bh)_mm512_set1_epi32(0x33803380);
  for (long n = 0; n < iterations; ++n) {
    for (int i = 0; i < 12; ++i) acc[i] = _mm512_dpbf16_ps(acc[i], a, b);
  }
  __m512 sum = acc[0];
  for (int i = 1; i < 12; ++i) sum = _mm512_add_ps(sum, acc[i]);
  return Lanes(sum);
}

enum class PeakKind { kFp32Fma, kBf16Dot };

inline bool HasAvx512() { return __builtin_cpu_supports("avx512f"); }

inline bool PeakAvailable(PeakKind kind) {
  if (kind == PeakKind::kFp32Fma) {
    return HasAvx512() || (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"));
  }
  return HasAvx512() && __builtin_cpu_supports("avx512bf16");
}

// Which registers the FP32 peak uses here.
inline const char* Fp32PeakIsa() { return HasAvx512() ? "avx512" : "avx2"; }

// GFLOP/s of `threads` threads running the chains at once; 0 where the CPU
// lacks the instructions.
inline double MeasurePeakGflops(PeakKind kind, int threads, double seconds = 0.3) {
  if (!PeakAvailable(kind)) return 0.0;
  const bool avx2 = kind == PeakKind::kFp32Fma && !HasAvx512();
  const double flop_per_iteration = 12 * (avx2 ? 8 : 16) * 2 * (kind == PeakKind::kBf16Dot ? 2 : 1);
  const long iterations = static_cast<long>(seconds * 3e9 / 12 * 2);
  std::vector<std::thread> pool;
  std::vector<float> sink(threads);
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] {
      sink[t] = kind == PeakKind::kBf16Dot ? Bf16Chains(iterations)
                : avx2                     ? FmaChainsAvx2(iterations)
                                           : FmaChains(iterations);
    });
  }
  for (std::thread& t : pool) t.join();
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  volatile float keep = sink[0];
  (void)keep;
  return threads * iterations * flop_per_iteration / elapsed / 1e9;
}

}  // namespace desac::bench
