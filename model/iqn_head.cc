#include "model/iqn_head.h"

#include <algorithm>
#include <cstddef>

namespace desac::model {
namespace {

// The kernels work on groups of 16 floats (the hidden width is a multiple of
// 16) held as 16 / L native vectors of L lanes: one AVX-512 register, two AVX2
// ones, four SSE ones. GCC lowers a 16-float vector type well only to AVX-512
// (for AVX2 it splits it through the stack: the update ran 8.6x slower on a Zen 1
// EPYC), so each instruction set's version of the kernels uses its own width.
// Reductions add the 16 lanes of a group in lane order, so every version sums
// in the same order.
constexpr int kLanes = 16;

typedef float V16 __attribute__((vector_size(64)));
typedef float V8 __attribute__((vector_size(32)));
typedef float V4 __attribute__((vector_size(16)));
typedef float V2 __attribute__((vector_size(8)));
typedef double V8d __attribute__((vector_size(64)));
typedef double V4d __attribute__((vector_size(32)));
typedef double V2d __attribute__((vector_size(16)));

// Per instruction set: the float vector F, the double vector D and the float
// vector DF of D's lane count (for the features), and the GEMM tile of kRows x
// kVectors vectors, the largest whose accumulators, B row and broadcast fit
// the register file: AVX-512 6 x 4 of 16 floats (24 of 32 registers), AVX2
// 6 x 2 of 8 (12 of 16), SSE 2 x 4 of 4 (8 of 16).
struct Avx512 {
  typedef V16 F;
  typedef V8d D;
  typedef V8 DF;
  static constexpr int kRows = 6, kVectors = 4;
};
struct Avx2 {
  typedef V8 F;
  typedef V4d D;
  typedef V4 DF;
  static constexpr int kRows = 6, kVectors = 2;
};
struct Sse {
  typedef V4 F;
  typedef V2d D;
  typedef V2 DF;
  static constexpr int kRows = 2, kVectors = 4;
};

#define DESAC_INLINE __attribute__((always_inline)) inline

template <typename V>
constexpr int Lanes() {
  return sizeof(V) / sizeof(V{}[0]);
}
template <typename V>
DESAC_INLINE V Load(const float* p) {
  typedef V Unaligned __attribute__((aligned(4), may_alias));
  return *reinterpret_cast<const Unaligned*>(p);
}
template <typename V>
DESAC_INLINE void Store(float* p, V v) {
  typedef V Unaligned __attribute__((aligned(4), may_alias));
  *reinterpret_cast<Unaligned*>(p) = v;
}
template <typename V>
DESAC_INLINE V Relu(V v) {
  return v > 0.0f ? v : V{};
}

// A group of 16 floats as native vectors; Sum adds its lanes in order.
template <typename V>
struct Group {
  static constexpr int kParts = kLanes / Lanes<V>();
  V part[kParts] = {};
  DESAC_INLINE float Sum() const {
    float s = 0.0f;
    for (int p = 0; p < kParts; ++p) {
      for (int i = 0; i < Lanes<V>(); ++i) s += part[p][i];
    }
    return s;
  }
};

// The quantile loss of one prediction against its row of targets (see
// QuantileRowLoss): 16 targets at a time for the pinball loss, which is what
// every preset uses; the scalar form otherwise.
template <typename V>
DESAC_INLINE void RowLoss(float z, float tau, const float* y, int target_quantiles, float kappa, float* loss,
                          float* slope) {
  if (kappa != 0.0f || target_quantiles % kLanes != 0) {
    QuantileRowLoss(z, tau, y, target_quantiles, kappa, loss, slope);
    return;
  }
  constexpr int L = Lanes<V>();
  Group<V> l, sl;
  for (int m = 0; m < target_quantiles; m += kLanes) {
#pragma GCC unroll 4
    for (int p = 0; p < Group<V>::kParts; ++p) {
      const V d = Load<V>(y + m + p * L) - z;
      const V w = d < 0.0f ? (1.0f - tau) - V{} : tau - V{};
      l.part[p] += w * (d < 0.0f ? -d : d);
      sl.part[p] += d > 0.0f ? w : (d < 0.0f ? -w : V{});
    }
  }
  *loss = l.Sum();
  *slope = sl.Sum();
}

// C[MR, L NV] = A[MR, kd] B[kd, L NV] + (accumulate ? C : bias or 0) for
// vectors of L lanes, with A(r, k) = a[r * a_rs + k * a_cs] and B row-major.
// MR x NV accumulators stay in registers; k runs in order, so every element is
// summed the same way whatever the caller and the tile shape.
template <typename V, int MR, int NV>
DESAC_INLINE void Tile(int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b, ptrdiff_t ldb, float* c,
                       ptrdiff_t ldc, const float* bias, bool accumulate) {
  constexpr int L = Lanes<V>();
  V acc[MR][NV];
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      acc[r][v] = accumulate ? Load<V>(c + r * ldc + v * L) : (bias != nullptr ? Load<V>(bias + v * L) : V{});
    }
  }
  for (int k = 0; k < kd; ++k) {
    V bv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) bv[v] = Load<V>(b + k * ldb + v * L);
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
      const float s = a[r * a_rs + k * a_cs];
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[r][v] += s * bv[v];
    }
  }
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) Store<V>(c + r * ldc + v * L, acc[r][v]);
  }
}

template <typename V, int MR, int NV>
DESAC_INLINE void GemmColumns(int m, int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b,
                              ptrdiff_t ldb, float* c, ptrdiff_t ldc, const float* bias, bool accumulate) {
  int r = 0;
  for (; r + MR <= m; r += MR) {
    Tile<V, MR, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
  }
  if constexpr (MR > 4) {
    for (; r + 4 <= m; r += 4) {
      Tile<V, 4, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
    }
  }
  if constexpr (MR > 2) {
    for (; r + 2 <= m; r += 2) {
      Tile<V, 2, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
    }
  }
  for (; r < m; ++r) Tile<V, 1, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
}

// C[m, n] = A[m, kd] B[kd, n] (+ C when accumulate, else + bias [n] or 0);
// n a multiple of 16, B and C row-major with leading dimension n; tiles of MR
// rows by NV vectors (fewer at the right edge).
template <typename V, int MR, int NV>
DESAC_INLINE void GemmTiled(int m, int n, int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b,
                            float* c, const float* bias, bool accumulate) {
  constexpr int L = Lanes<V>();
  static_assert(NV * L % kLanes == 0, "a tile spans whole 16-column groups");
  int n0 = 0;
  for (; n0 + NV * L <= n; n0 += NV * L) {
    GemmColumns<V, MR, NV>(m, kd, a, a_rs, a_cs, b + n0, n, c + n0, n, bias != nullptr ? bias + n0 : nullptr,
                           accumulate);
  }
  if constexpr (NV * L > kLanes) {
    // The 16-column groups that remain, as one narrower tile.
    for (; n0 < n; n0 += kLanes) {
      GemmColumns<V, MR, kLanes / L>(m, kd, a, a_rs, a_cs, b + n0, n, c + n0, n, bias != nullptr ? bias + n0 : nullptr,
                                     accumulate);
    }
  }
}

template <typename Isa>
DESAC_INLINE void GemmFor(int m, int n, int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b,
                          float* c, const float* bias, bool accumulate) {
  GemmTiled<typename Isa::F, Isa::kRows, Isa::kVectors>(m, n, kd, a, a_rs, a_cs, b, c, bias, accumulate);
}

// One version per instruction set, chosen by the tag. Not inlined, so the
// unrolled tiles exist once per version.
__attribute__((target("arch=x86-64-v4"), noinline)) void Gemm(Avx512, int m, int n, int kd, const float* a,
                                                              ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b, float* c,
                                                              const float* bias, bool accumulate) {
  GemmFor<Avx512>(m, n, kd, a, a_rs, a_cs, b, c, bias, accumulate);
}
__attribute__((target("arch=x86-64-v3"), noinline)) void Gemm(Avx2, int m, int n, int kd, const float* a,
                                                              ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b, float* c,
                                                              const float* bias, bool accumulate) {
  GemmFor<Avx2>(m, n, kd, a, a_rs, a_cs, b, c, bias, accumulate);
}
__attribute__((noinline)) void Gemm(Sse, int m, int n, int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs,
                                    const float* b, float* c, const float* bias, bool accumulate) {
  GemmFor<Sse>(m, n, kd, a, a_rs, a_cs, b, c, bias, accumulate);
}

// cos(pi tau) = -sin(pi (tau - 1/2)) by its Taylor series to x^21, |x| <= pi/2
// for tau in [0, 1]: truncation below 2e-18.
template <typename T>
DESAC_INLINE T CosPiTau(T tau) {
  constexpr double kPi = 3.14159265358979323846;
  const T x = kPi * (tau - 0.5), x2 = x * x;
  T p = 1.0 - x2 * 0.0;
  for (int n = 21; n >= 3; n -= 2) p = 1.0 - p * x2 * (1.0 / (n * (n - 1)));
  return -x * p;
}

// Features of `rows` taus (a multiple of 8), column-major with leading
// dimension ld: ft[j * ld + r] = cos(pi j tau_r). The recurrence runs in
// double over a vector of rows at a time, held in registers, rounded to float
// once; each lane is computed on its own, whatever the vector width.
template <typename Isa>
DESAC_INLINE void CosineFeatures(const float* taus, int rows, int embedding, ptrdiff_t ld, float* ft) {
  typedef typename Isa::D D;
  typedef typename Isa::DF DF;
  constexpr int L = Lanes<D>();
  for (int r = 0; r < rows; r += L) {
    D tau;
    for (int i = 0; i < L; ++i) tau[i] = taus[r + i];
    const D c1 = CosPiTau(tau), two_c1 = 2.0 * c1;
    D prev = 1.0 - c1 * 0.0, cur = c1;
    Store<DF>(ft + r, __builtin_convertvector(prev, DF));
    for (int j = 1; j < embedding; ++j) {
      Store<DF>(ft + j * ld + r, __builtin_convertvector(cur, DF));
      const D next = two_c1 * cur - prev;
      prev = cur;
      cur = next;
    }
  }
}

enum class Mode { kForward, kQuantileLoss, kMeanInput };

struct Job {
  Mode mode;
  const IqnHeadWeights* w;
  const float* phi;   // [B, H]
  const float* taus;  // [B, K]
  int batch, quantiles;
  float* z;                       // kForward: [B, K]
  const float* y;                 // kQuantileLoss: [B, K']
  int target_quantiles;           // kQuantileLoss
  float kappa;                    // kQuantileLoss
  const IqnHeadGradients* grads;  // kQuantileLoss
  float* dphi;                    // kQuantileLoss, kMeanInput: [B, H]
  float* q;                       // kMeanInput: [B]
};

// Rows per block: a few hundred, so a block's activations (about 6 x rows x H
// floats) stay in L2 and the weight-gradient products still see long sums.
constexpr int kBlockRows = 128;

// Scratch layout (floats) for a job: transposed weights, the embedding
// gradient (transposed), the block's features and activations.
struct Scratch {
  float *we_t, *wm_t, *dwe_t, *ft, *ea, *mx, *ha, *d1, *d2, *dz;
  float *g_embed_bias, *g_merge_bias, *g_out;  // this job's bias and output gradients
  float* taus;                                 // the block's taus, padded with zeros to a multiple of 8 rows
};

// A block's rows rounded up to the features' 8-row groups.
int PaddedRows(int rows) { return (rows + 7) / 8 * 8; }

size_t ScratchFloats(int e, int h, int rows) {
  const size_t padded = PaddedRows(rows);
  return (2 * static_cast<size_t>(e) + h + 3) * h + padded * (e + 5 * h + 2);
}

Scratch Carve(float* p, int e, int h, int rows) {
  const size_t padded = PaddedRows(rows);
  Scratch s;
  auto take = [&p](size_t n) {
    float* out = p;
    p += n;
    return out;
  };
  s.we_t = take(static_cast<size_t>(e) * h);
  s.wm_t = take(static_cast<size_t>(h) * h);
  s.dwe_t = take(static_cast<size_t>(e) * h);
  s.ft = take(static_cast<size_t>(e) * padded);
  s.ea = take(padded * h);
  s.mx = take(padded * h);
  s.ha = take(padded * h);
  s.d1 = take(padded * h);
  s.d2 = take(padded * h);
  s.dz = take(padded);
  s.taus = take(padded);
  s.g_embed_bias = take(3 * static_cast<size_t>(h));
  s.g_merge_bias = s.g_embed_bias + h;
  s.g_out = s.g_embed_bias + 2 * h;
  return s;
}

// The whole job for one instruction set. Returns the loss (kQuantileLoss),
// else 0.
template <typename Isa>
DESAC_INLINE double RunJobFor(const Job& job, float* scratch) {
  typedef typename Isa::F V;
  constexpr int L = Lanes<V>();
  const IqnHeadWeights& w = *job.w;
  const int e = w.embedding, h = w.hidden, k = job.quantiles;
  const int per_block = std::max(1, kBlockRows / k);
  const Scratch s = Carve(scratch, e, h, per_block * k);
  const ptrdiff_t ld = PaddedRows(per_block * k);  // the features' leading dimension
  const bool loss_mode = job.mode == Mode::kQuantileLoss;
  const bool backward = job.mode != Mode::kForward;

  for (int o = 0; o < h; ++o) {
    for (int j = 0; j < e; ++j) s.we_t[j * h + o] = w.embed_weight[o * e + j];
    for (int i = 0; i < h; ++i) s.wm_t[i * h + o] = w.merge_weight[o * h + i];
  }
  if (loss_mode) {
    std::fill(s.dwe_t, s.dwe_t + static_cast<size_t>(e) * h, 0.0f);
    std::fill(s.g_embed_bias, s.g_embed_bias + 3 * h, 0.0f);
  }
  if (backward) std::fill(job.dphi, job.dphi + static_cast<size_t>(job.batch) * h, 0.0f);
  const double loss_scale = loss_mode ? 1.0 / (static_cast<double>(job.batch) * job.target_quantiles) : 0.0;
  double total = 0.0;
  float out_bias_grad = 0.0f;

  for (int b0 = 0; b0 < job.batch; b0 += per_block) {
    const int nb = std::min(per_block, job.batch - b0), rows = nb * k;
    const float* taus = job.taus + static_cast<ptrdiff_t>(b0) * k;
    const float* phi = job.phi + static_cast<ptrdiff_t>(b0) * h;

    // Forward: features, embedding (ReLU), product with phi, merge (ReLU), output.
    std::copy(taus, taus + rows, s.taus);
    std::fill(s.taus + rows, s.taus + PaddedRows(rows), 0.0f);
    CosineFeatures<Isa>(s.taus, PaddedRows(rows), e, ld, s.ft);
    Gemm(Isa{}, rows, h, e, s.ft, 1, ld, s.we_t, s.ea, w.embed_bias, false);
    for (int r = 0; r < rows; ++r) {
      float* ea = s.ea + r * h;
      float* mx = s.mx + r * h;
      const float* ph = phi + (r / k) * h;
      for (int o = 0; o < h; o += L) {
        const V v = Relu(Load<V>(ea + o));
        Store(ea + o, v);
        Store(mx + o, v * Load<V>(ph + o));
      }
    }
    Gemm(Isa{}, rows, h, h, s.mx, h, 1, s.wm_t, s.ha, w.merge_bias, false);
    for (int r = 0; r < rows; ++r) {
      float* ha = s.ha + r * h;
      Group<V> acc;
      for (int o = 0; o < h; o += kLanes) {
#pragma GCC unroll 4
        for (int p = 0; p < Group<V>::kParts; ++p) {
          const V v = Relu(Load<V>(ha + o + p * L));
          Store(ha + o + p * L, v);
          acc.part[p] += v * Load<V>(w.out_weight + o + p * L);
        }
      }
      s.dz[r] = acc.Sum() + w.out_bias;  // z for now; its gradient below
    }
    if (job.mode == Mode::kForward) {
      std::copy(s.dz, s.dz + rows, job.z + static_cast<ptrdiff_t>(b0) * k);
      continue;
    }

    // d(objective)/dz per row.
    if (loss_mode) {
      for (int r = 0; r < rows; ++r) {
        float loss, slope;
        RowLoss<V>(s.dz[r], taus[r], job.y + static_cast<ptrdiff_t>(b0 + r / k) * job.target_quantiles,
                   job.target_quantiles, job.kappa, &loss, &slope);
        total += loss;
        s.dz[r] = static_cast<float>(-slope * loss_scale);
      }
    } else {
      for (int b = 0; b < nb; ++b) {
        float sum = 0.0f;
        for (int j = 0; j < k; ++j) sum += s.dz[b * k + j];
        job.q[b0 + b] = sum / static_cast<float>(k);
      }
      std::fill(s.dz, s.dz + rows, 1.0f / static_cast<float>(k));
    }

    // Output layer and merge ReLU: d1 = dL/d(merge pre-activation).
    for (int r = 0; r < rows; ++r) {
      const float* ha = s.ha + r * h;
      float* d1 = s.d1 + r * h;
      const float dz = s.dz[r];
      for (int o = 0; o < h; o += L) {
        const V v = Load<V>(ha + o);
        const V d = v > 0.0f ? dz * Load<V>(w.out_weight + o) : V{};
        Store(d1 + o, d);
        if (loss_mode) {
          Store(s.g_out + o, Load<V>(s.g_out + o) + dz * v);
          Store(s.g_merge_bias + o, Load<V>(s.g_merge_bias + o) + d);
        }
      }
      out_bias_grad += dz;
    }
    if (loss_mode) {
      // d merge_weight[o, i] += sum_r d1[r, o] mx[r, i]
      Gemm(Isa{}, h, h, rows, s.d1, 1, h, s.mx, job.grads->merge_weight, nullptr, true);
    }
    // d2 = dL/d(product) = d1 merge_weight.
    Gemm(Isa{}, rows, h, h, s.d1, h, 1, w.merge_weight, s.d2, nullptr, false);
    for (int r = 0; r < rows; ++r) {
      const float* ea = s.ea + r * h;
      const float* ph = phi + (r / k) * h;
      float* d2 = s.d2 + r * h;
      float* dphi = job.dphi + static_cast<ptrdiff_t>(b0 + r / k) * h;
      for (int o = 0; o < h; o += L) {
        const V a = Load<V>(ea + o), d = Load<V>(d2 + o);
        Store(dphi + o, Load<V>(dphi + o) + d * a);
        const V de = a > 0.0f ? d * Load<V>(ph + o) : V{};  // dL/d(embedding pre-activation)
        Store(d2 + o, de);
        if (loss_mode) Store(s.g_embed_bias + o, Load<V>(s.g_embed_bias + o) + de);
      }
    }
    if (loss_mode) {
      // d embed_weight[o, j] = sum_r d2[r, o] ft[j, r], accumulated transposed.
      Gemm(Isa{}, e, h, rows, s.ft, ld, 1, s.d2, s.dwe_t, nullptr, true);
    }
  }

  if (loss_mode) {
    const IqnHeadGradients& g = *job.grads;
    for (int o = 0; o < h; ++o) {
      for (int j = 0; j < e; ++j) g.embed_weight[o * e + j] += s.dwe_t[j * h + o];
      g.embed_bias[o] += s.g_embed_bias[o];
      g.merge_bias[o] += s.g_merge_bias[o];
      g.out_weight[o] += s.g_out[o];
    }
    *g.out_bias += out_bias_grad;
  }
  return total * loss_scale;
}

__attribute__((target("arch=x86-64-v4"))) double RunJob(Avx512, const Job& job, float* scratch) {
  return RunJobFor<Avx512>(job, scratch);
}
__attribute__((target("arch=x86-64-v3"))) double RunJob(Avx2, const Job& job, float* scratch) {
  return RunJobFor<Avx2>(job, scratch);
}
double RunJob(Sse, const Job& job, float* scratch) { return RunJobFor<Sse>(job, scratch); }

double RunJob(KernelIsa isa, const Job& job, float* scratch) {
  switch (isa) {
    case KernelIsa::kAvx512:
      return RunJob(Avx512{}, job, scratch);
    case KernelIsa::kAvx2:
      return RunJob(Avx2{}, job, scratch);
    case KernelIsa::kBaseline:
      break;
  }
  return RunJob(Sse{}, job, scratch);
}

}  // namespace

void CosineFeatureRow(float tau, int embedding, float* out) {
  const float taus[8] = {tau};
  std::vector<float> ft(8 * static_cast<size_t>(embedding));
  CosineFeatures<Sse>(taus, 8, embedding, 8, ft.data());
  for (int j = 0; j < embedding; ++j) out[j] = ft[8 * j];
}

bool IqnHeadSupports(int embedding, int hidden) { return embedding >= 1 && hidden >= kLanes && hidden % kLanes == 0; }

bool KernelIsaSupported(KernelIsa isa) {
  switch (isa) {
    case KernelIsa::kAvx512:
      return __builtin_cpu_supports("x86-64-v4");
    case KernelIsa::kAvx2:
      return __builtin_cpu_supports("x86-64-v3");
    case KernelIsa::kBaseline:
      break;
  }
  return true;
}

KernelIsa BestKernelIsa() {
  for (KernelIsa isa : {KernelIsa::kAvx512, KernelIsa::kAvx2}) {
    if (KernelIsaSupported(isa)) return isa;
  }
  return KernelIsa::kBaseline;
}

const char* KernelIsaName(KernelIsa isa) {
  switch (isa) {
    case KernelIsa::kAvx512:
      return "avx512";
    case KernelIsa::kAvx2:
      return "avx2";
    case KernelIsa::kBaseline:
      break;
  }
  return "baseline";
}

namespace {

double RunWithScratch(KernelIsa isa, const Job& job, std::vector<float>& scratch) {
  const int rows = std::max(1, kBlockRows / job.quantiles) * job.quantiles;
  const size_t need = ScratchFloats(job.w->embedding, job.w->hidden, rows);
  if (scratch.size() < need) scratch.resize(need);
  return RunJob(isa, job, scratch.data());
}

}  // namespace

void IqnHead::Forward(const IqnHeadWeights& w, const float* phi, const float* taus, int batch, int quantiles,
                      float* z) {
  Job job{Mode::kForward, &w, phi, taus, batch, quantiles, z, nullptr, 0, 0.0f, nullptr, nullptr, nullptr};
  RunWithScratch(isa_, job, scratch_);
}

double IqnHead::QuantileLossBackward(const IqnHeadWeights& w, const float* phi, const float* taus, int batch,
                                     int quantiles, const float* y, int target_quantiles, float kappa,
                                     const IqnHeadGradients& grads, float* dphi) {
  Job job{Mode::kQuantileLoss, &w,    phi,    taus, batch,  quantiles, nullptr, y,
          target_quantiles,    kappa, &grads, dphi, nullptr};
  return RunWithScratch(isa_, job, scratch_);
}

void IqnHead::MeanInputGradient(const IqnHeadWeights& w, const float* phi, const float* taus, int batch, int quantiles,
                                float* q, float* dphi) {
  Job job{Mode::kMeanInput, &w, phi, taus, batch, quantiles, nullptr, nullptr, 0, 0.0f, nullptr, dphi, q};
  RunWithScratch(isa_, job, scratch_);
}

}  // namespace desac::model
