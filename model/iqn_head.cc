#include "model/iqn_head.h"

#include <algorithm>
#include <cstddef>

namespace desac::model {
namespace {

// 16 floats: one AVX-512 register, two AVX2 ones, four SSE ones; GCC lowers the
// same code to whichever instruction set the clone is built for.
typedef float V16 __attribute__((vector_size(64)));
typedef float V16u __attribute__((vector_size(64), aligned(4), may_alias));
constexpr int kLanes = 16;

#define DESAC_INLINE __attribute__((always_inline)) inline

DESAC_INLINE V16 Load(const float* p) { return *reinterpret_cast<const V16u*>(p); }
DESAC_INLINE void Store(float* p, V16 v) { *reinterpret_cast<V16u*>(p) = v; }
DESAC_INLINE V16 Relu(V16 v) { return v > 0.0f ? v : V16{}; }
// The lanes' sum, in lane order.
DESAC_INLINE float Sum(V16 v) {
  float s = 0.0f;
  for (int i = 0; i < kLanes; ++i) s += v[i];
  return s;
}

// The quantile loss of one prediction against its row of targets (see
// QuantileRowLoss): 16 targets at a time for the pinball loss, which is what
// every preset uses; the scalar form otherwise.
DESAC_INLINE void RowLoss(float z, float tau, const float* y, int target_quantiles, float kappa,
                          float* loss, float* slope) {
  if (kappa != 0.0f || target_quantiles % kLanes != 0) {
    QuantileRowLoss(z, tau, y, target_quantiles, kappa, loss, slope);
    return;
  }
  V16 l = {}, sl = {};
  for (int m = 0; m < target_quantiles; m += kLanes) {
    const V16 d = Load(y + m) - z;
    const V16 w = d < 0.0f ? (1.0f - tau) - V16{} : tau - V16{};
    l += w * (d < 0.0f ? -d : d);
    sl += d > 0.0f ? w : (d < 0.0f ? -w : V16{});
  }
  *loss = Sum(l);
  *slope = Sum(sl);
}

// C[MR, 16 NV] = A[MR, kd] B[kd, 16 NV] + (accumulate ? C : bias or 0), with
// A(r, k) = a[r * a_rs + k * a_cs] and B row-major. MR x NV accumulators stay
// in registers (6 x 4 = 24 of AVX-512's 32); k runs in order, so every element
// is summed the same way whatever the caller.
template <int MR, int NV>
DESAC_INLINE void Tile(int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs, const float* b,
                       ptrdiff_t ldb, float* c, ptrdiff_t ldc, const float* bias, bool accumulate) {
  V16 acc[MR][NV];
#pragma GCC unroll 8
  for (int r = 0; r < MR; ++r) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      acc[r][v] = accumulate ? Load(c + r * ldc + v * kLanes)
                             : (bias != nullptr ? Load(bias + v * kLanes) : V16{});
    }
  }
  for (int k = 0; k < kd; ++k) {
    V16 bv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) bv[v] = Load(b + k * ldb + v * kLanes);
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
    for (int v = 0; v < NV; ++v) Store(c + r * ldc + v * kLanes, acc[r][v]);
  }
}

template <int NV>
DESAC_INLINE void GemmColumns(int m, int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs,
                              const float* b, ptrdiff_t ldb, float* c, ptrdiff_t ldc,
                              const float* bias, bool accumulate) {
  constexpr int kRows = 6;
  int r = 0;
  for (; r + kRows <= m; r += kRows) {
    Tile<kRows, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
  }
  for (; r + 4 <= m; r += 4) {
    Tile<4, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
  }
  for (; r + 2 <= m; r += 2) {
    Tile<2, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
  }
  if (r < m) Tile<1, NV>(kd, a + r * a_rs, a_rs, a_cs, b, ldb, c + r * ldc, ldc, bias, accumulate);
}

// C[m, n] = A[m, kd] B[kd, n] (+ C when accumulate, else + bias [n] or 0);
// n a multiple of 16, B and C row-major with leading dimension n. Cloned per
// instruction set on its own (not inlined into its callers), which keeps the
// unrolled tiles to one copy per clone.
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"), noinline)) void Gemm(int m, int n, int kd, const float* a, ptrdiff_t a_rs, ptrdiff_t a_cs,
                       const float* b, float* c, const float* bias, bool accumulate) {
  for (int n0 = 0; n0 < n; n0 += 4 * kLanes) {
    const float* bn = b + n0;
    float* cn = c + n0;
    const float* biasn = bias != nullptr ? bias + n0 : nullptr;
    switch (std::min(4, (n - n0) / kLanes)) {
      case 4: GemmColumns<4>(m, kd, a, a_rs, a_cs, bn, n, cn, n, biasn, accumulate); break;
      case 3: GemmColumns<3>(m, kd, a, a_rs, a_cs, bn, n, cn, n, biasn, accumulate); break;
      case 2: GemmColumns<2>(m, kd, a, a_rs, a_cs, bn, n, cn, n, biasn, accumulate); break;
      default: GemmColumns<1>(m, kd, a, a_rs, a_cs, bn, n, cn, n, biasn, accumulate); break;
    }
  }
}

typedef double V8d __attribute__((vector_size(64)));
typedef float V8f __attribute__((vector_size(32)));
typedef float V8fu __attribute__((vector_size(32), aligned(4), may_alias));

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
// double over 8 rows at a time, held in registers, rounded to float once.
DESAC_INLINE void CosineFeatures(const float* taus, int rows, int embedding, ptrdiff_t ld, float* ft) {
  for (int r = 0; r < rows; r += 8) {
    V8d tau;
    for (int i = 0; i < 8; ++i) tau[i] = taus[r + i];
    const V8d c1 = CosPiTau(tau), two_c1 = 2.0 * c1;
    V8d prev = 1.0 - c1 * 0.0, cur = c1;
    *reinterpret_cast<V8fu*>(ft + r) = __builtin_convertvector(prev, V8f);
    for (int j = 1; j < embedding; ++j) {
      *reinterpret_cast<V8fu*>(ft + j * ld + r) = __builtin_convertvector(cur, V8f);
      const V8d next = two_c1 * cur - prev;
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
  float* z;                  // kForward: [B, K]
  const float* y;            // kQuantileLoss: [B, K']
  int target_quantiles;      // kQuantileLoss
  float kappa;               // kQuantileLoss
  const IqnHeadGradients* grads;  // kQuantileLoss
  float* dphi;               // kQuantileLoss, kMeanInput: [B, H]
  float* q;                  // kMeanInput: [B]
};

// Rows per block: a few hundred, so a block's activations (about 6 x rows x H
// floats) stay in L2 and the weight-gradient products still see long sums.
constexpr int kBlockRows = 128;

// Scratch layout (floats) for a job: transposed weights, the embedding
// gradient (transposed), the block's features and activations.
struct Scratch {
  float *we_t, *wm_t, *dwe_t, *ft, *ea, *mx, *ha, *d1, *d2, *dz;
  float *g_embed_bias, *g_merge_bias, *g_out;  // this job's bias and output gradients
  float* taus;  // the block's taus, padded with zeros to a multiple of 8 rows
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

// The whole job, built once per instruction set; the CPU picks the clone at
// load time. Returns the loss (kQuantileLoss), else 0.
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) double RunJob(
    const Job& job, float* scratch) {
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
    CosineFeatures(s.taus, PaddedRows(rows), e, ld, s.ft);
    Gemm(rows, h, e, s.ft, 1, ld, s.we_t, s.ea, w.embed_bias, false);
    for (int r = 0; r < rows; ++r) {
      float* ea = s.ea + r * h;
      float* mx = s.mx + r * h;
      const float* ph = phi + (r / k) * h;
      for (int o = 0; o < h; o += kLanes) {
        const V16 v = Relu(Load(ea + o));
        Store(ea + o, v);
        Store(mx + o, v * Load(ph + o));
      }
    }
    Gemm(rows, h, h, s.mx, h, 1, s.wm_t, s.ha, w.merge_bias, false);
    for (int r = 0; r < rows; ++r) {
      float* ha = s.ha + r * h;
      V16 acc = {};
      for (int o = 0; o < h; o += kLanes) {
        const V16 v = Relu(Load(ha + o));
        Store(ha + o, v);
        acc += v * Load(w.out_weight + o);
      }
      s.dz[r] = Sum(acc) + w.out_bias;  // z for now; its gradient below
    }
    if (job.mode == Mode::kForward) {
      std::copy(s.dz, s.dz + rows, job.z + static_cast<ptrdiff_t>(b0) * k);
      continue;
    }

    // d(objective)/dz per row.
    if (loss_mode) {
      for (int r = 0; r < rows; ++r) {
        float loss, slope;
        RowLoss(s.dz[r], taus[r], job.y + static_cast<ptrdiff_t>(b0 + r / k) * job.target_quantiles,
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
      for (int o = 0; o < h; o += kLanes) {
        const V16 v = Load(ha + o);
        const V16 d = v > 0.0f ? dz * Load(w.out_weight + o) : V16{};
        Store(d1 + o, d);
        if (loss_mode) {
          Store(s.g_out + o, Load(s.g_out + o) + dz * v);
          Store(s.g_merge_bias + o, Load(s.g_merge_bias + o) + d);
        }
      }
      out_bias_grad += dz;
    }
    if (loss_mode) {
      // d merge_weight[o, i] += sum_r d1[r, o] mx[r, i]
      Gemm(h, h, rows, s.d1, 1, h, s.mx, job.grads->merge_weight, nullptr, true);
    }
    // d2 = dL/d(product) = d1 merge_weight.
    Gemm(rows, h, h, s.d1, h, 1, w.merge_weight, s.d2, nullptr, false);
    for (int r = 0; r < rows; ++r) {
      const float* ea = s.ea + r * h;
      const float* ph = phi + (r / k) * h;
      float* d2 = s.d2 + r * h;
      float* dphi = job.dphi + static_cast<ptrdiff_t>(b0 + r / k) * h;
      for (int o = 0; o < h; o += kLanes) {
        const V16 a = Load(ea + o), d = Load(d2 + o);
        Store(dphi + o, Load(dphi + o) + d * a);
        const V16 de = a > 0.0f ? d * Load(ph + o) : V16{};  // dL/d(embedding pre-activation)
        Store(d2 + o, de);
        if (loss_mode) Store(s.g_embed_bias + o, Load(s.g_embed_bias + o) + de);
      }
    }
    if (loss_mode) {
      // d embed_weight[o, j] = sum_r d2[r, o] ft[j, r], accumulated transposed.
      Gemm(e, h, rows, s.ft, ld, 1, s.d2, s.dwe_t, nullptr, true);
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

}  // namespace

void CosineFeatureRow(float tau, int embedding, float* out) {
  const float taus[8] = {tau};
  std::vector<float> ft(8 * static_cast<size_t>(embedding));
  CosineFeatures(taus, 8, embedding, 8, ft.data());
  for (int j = 0; j < embedding; ++j) out[j] = ft[8 * j];
}

bool IqnHeadSupports(int embedding, int hidden) {
  return embedding >= 1 && hidden >= kLanes && hidden % kLanes == 0;
}

const char* IqnHeadKernelTarget() {
  if (__builtin_cpu_supports("x86-64-v4")) return "avx512";
  if (__builtin_cpu_supports("x86-64-v3")) return "avx2";
  return "baseline";
}

namespace {

double RunWithScratch(const Job& job, std::vector<float>& scratch) {
  const int rows = std::max(1, kBlockRows / job.quantiles) * job.quantiles;
  const size_t need = ScratchFloats(job.w->embedding, job.w->hidden, rows);
  if (scratch.size() < need) scratch.resize(need);
  return RunJob(job, scratch.data());
}

}  // namespace

void IqnHead::Forward(const IqnHeadWeights& w, const float* phi, const float* taus, int batch,
                      int quantiles, float* z) {
  Job job{Mode::kForward, &w, phi, taus, batch, quantiles, z, nullptr, 0, 0.0f, nullptr, nullptr, nullptr};
  RunWithScratch(job, scratch_);
}

double IqnHead::QuantileLossBackward(const IqnHeadWeights& w, const float* phi, const float* taus,
                                     int batch, int quantiles, const float* y, int target_quantiles,
                                     float kappa, const IqnHeadGradients& grads, float* dphi) {
  Job job{Mode::kQuantileLoss, &w, phi,   taus,   batch,  quantiles, nullptr,
          y,                   target_quantiles, kappa, &grads, dphi, nullptr};
  return RunWithScratch(job, scratch_);
}

void IqnHead::MeanInputGradient(const IqnHeadWeights& w, const float* phi, const float* taus,
                                int batch, int quantiles, float* q, float* dphi) {
  Job job{Mode::kMeanInput, &w, phi, taus, batch, quantiles, nullptr, nullptr, 0, 0.0f, nullptr, dphi, q};
  RunWithScratch(job, scratch_);
}

}  // namespace desac::model
