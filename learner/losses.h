// The loss math of ALGORITHM.md, as torch functions so tests can check them
// against hand-computed values. Internal to desac_learner and its tests.
#pragma once

#include <ATen/core/Generator.h>
#include <torch/types.h>

namespace desac::learner::internal {

// Quantile regression loss of ALGORITHM.md step 5 for predictions z [B, K] at
// levels taus [B, K] against targets y [B, K']: with delta_jk = y_k - z_j,
// rho = |tau_j - 1{delta_jk < 0}| L(delta_jk) and loss = mean_b sum_j mean_k rho.
// L is |d| for kappa = 0 (pinball), else the Huber loss divided by kappa.
// Gradients flow to z only (taus and y are constants of the loss).
torch::Tensor QuantileLoss(const torch::Tensor& z, const torch::Tensor& taus, const torch::Tensor& y, double kappa);

// ALGORITHM.md step 4: y = r + w_e u_e + w_a u_a + gamma (1 - terminated)
// (mean_i Zt_i - alpha log pi'), from reward, not_done, ue, ua [B, 1], target
// quantiles zt [N, B, K'] and next_log_pi [B, 1]; returns [B, K'].
torch::Tensor DistributionalTarget(const torch::Tensor& reward, const torch::Tensor& not_done, const torch::Tensor& zt,
                                   const torch::Tensor& next_log_pi, double alpha, double gamma,
                                   const torch::Tensor& ue, const torch::Tensor& ua, double epistemic_weight,
                                   double aleatoric_weight);

// SAC: y = r + gamma (1 - terminated) (min_i Qt_i - alpha log pi'), qt [N, B, 1]; returns [B, 1].
torch::Tensor SacTarget(const torch::Tensor& reward, const torch::Tensor& not_done, const torch::Tensor& qt,
                        const torch::Tensor& next_log_pi, double alpha, double gamma);

// ALGORITHM.md step 7: -mean_b(log_alpha (log pi^ + target_entropy)), log pi^ detached.
torch::Tensor AlphaLoss(const torch::Tensor& log_alpha, const torch::Tensor& log_pi, double target_entropy);

// The CVaR_beta distortion of step 6: taus beta * U(0, 1), [B, K].
torch::Tensor CvarTaus(int64_t batch, int64_t quantiles, double beta, at::Generator& generator);

}  // namespace desac::learner::internal
