// The fused IQN critic head (ALGORITHM.md "Quantile critic"): for the [B, K]
// rows of one critic, the cosine features cos(pi j tau), the embedding layer,
// the product with phi(s, a), the merge layer and the output layer, forward and
// with a hand-derived backward. Rows are streamed in blocks that stay in cache,
// so none of the [B*K, H] activations of the LibTorch graph is materialised,
// and the products run on register-blocked kernels built per instruction set
// (AVX-512, AVX2, baseline), picked at run time from the CPU, never from BLAS
// settings.
//
// No torch: plain float arrays in torch's Linear layout (weight [out, in],
// row-major). Every loop runs serially in a fixed order, so a result depends
// only on the inputs and the CPU's instruction set, never on thread counts.
//
// Not thread-safe: an IqnHead holds scratch memory; use one per thread.
#pragma once

#include <vector>

namespace desac::model {

// One critic's head weights (borrowed).
struct IqnHeadWeights {
  int embedding = 0;                    // E
  int hidden = 0;                       // H
  const float* embed_weight = nullptr;  // [H, E]
  const float* embed_bias = nullptr;    // [H]
  const float* merge_weight = nullptr;  // [H, H]
  const float* merge_bias = nullptr;    // [H]
  const float* out_weight = nullptr;    // [H] (the [1, H] output layer)
  float out_bias = 0.0f;
};

// Gradients of the head's weights, same shapes as IqnHeadWeights; added to (+=).
struct IqnHeadGradients {
  float* embed_weight = nullptr;
  float* embed_bias = nullptr;
  float* merge_weight = nullptr;
  float* merge_bias = nullptr;
  float* out_weight = nullptr;
  float* out_bias = nullptr;  // one value
};

// The quantile loss of ALGORITHM.md step 5 for one prediction z at level tau
// against the K' targets of its row: adds sum_k |tau - 1{d_k < 0}| L(d_k), d_k =
// y_k - z, to *loss and its derivative in z to *slope (negated: d loss / dz =
// -slope). L(d) = |d| for kappa = 0, else the Huber loss divided by kappa.
inline void QuantileRowLoss(float z, float tau, const float* y, int target_quantiles, float kappa, float* loss,
                            float* slope) {
  float l_sum = 0.0f, s_sum = 0.0f;
  for (int m = 0; m < target_quantiles; ++m) {
    const float d = y[m] - z;
    const float w = d < 0.0f ? 1.0f - tau : tau;
    const float a = d < 0.0f ? -d : d;
    float l, dl;
    if (kappa == 0.0f || a > kappa) {
      l = kappa == 0.0f ? a : a - 0.5f * kappa;
      dl = d > 0.0f ? 1.0f : (d < 0.0f ? -1.0f : 0.0f);
    } else {
      l = 0.5f * d * d / kappa;
      dl = d / kappa;
    }
    l_sum += w * l;
    s_sum += w * dl;
  }
  *loss = l_sum;
  *slope = s_sum;
}

// cos(pi j tau) for j = 0..embedding-1 into out, by the Chebyshev recurrence
// cos((j+1)x) = 2 cos(x) cos(jx) - cos((j-1)x) in double precision (one FMA a
// feature instead of a transcendental), rounded to float: within 1e-6 of the
// exact value for tau in [0, 1] and j < 64 (tested).
void CosineFeatureRow(float tau, int embedding, float* out);

// Whether the fused head handles these sizes: H a multiple of 16 (the kernels'
// vector width), E >= 1.
bool IqnHeadSupports(int embedding, int hidden);

// The kernels' versions, one per instruction set (x86-64-v4, v3, baseline).
enum class KernelIsa { kAvx512, kAvx2, kBaseline };
bool KernelIsaSupported(KernelIsa isa);
// The fastest version this CPU runs; what a default IqnHead uses.
KernelIsa BestKernelIsa();
// "avx512", "avx2" or "baseline".
const char* KernelIsaName(KernelIsa isa);

class IqnHead {
 public:
  // isa: a version this CPU supports (tests run every one).
  explicit IqnHead(KernelIsa isa = BestKernelIsa()) : isa_(isa) {}

  // z [B, K] = Z(phi, taus) for phi [B, H] and taus [B, K].
  void Forward(const IqnHeadWeights& w, const float* phi, const float* taus, int batch, int quantiles, float* z);

  // The critic's step (ALGORITHM.md step 5): the quantile loss of Z(phi, taus)
  // against y [B, K'], mean_b sum_j mean_k rho, returned; its gradients are
  // added to `grads` and written to dphi [B, H] (d loss / d phi).
  double QuantileLossBackward(const IqnHeadWeights& w, const float* phi, const float* taus, int batch, int quantiles,
                              const float* y, int target_quantiles, float kappa, const IqnHeadGradients& grads,
                              float* dphi);

  // The actor's step through this critic: q [B] = mean_k Z(phi, taus) and
  // dphi [B, H] = d (sum_b q_b) / d phi; no weight gradients.
  void MeanInputGradient(const IqnHeadWeights& w, const float* phi, const float* taus, int batch, int quantiles,
                         float* q, float* dphi);

 private:
  KernelIsa isa_;
  std::vector<float> scratch_;
};

}  // namespace desac::model
