// The loss math of ALGORITHM.md, as torch functions so tests can check them
// against hand-computed values. Internal to desac_learner and its tests.
#pragma once

#include <torch/types.h>

namespace desac::learner::internal {

// Quantile regression loss of ALGORITHM.md step 5 for predictions z [B, K] at
// levels taus [B, K] against targets y [B, K']: with delta_jk = y_k - z_j,
// rho = |tau_j - 1{delta_jk < 0}| L(delta_jk) and loss = mean_b sum_j mean_k rho.
// L is |d| for kappa = 0 (pinball), else the Huber loss divided by kappa.
// Gradients flow to z only (taus and y are constants of the loss).
torch::Tensor QuantileLoss(const torch::Tensor& z, const torch::Tensor& taus,
                           const torch::Tensor& y, double kappa);

}  // namespace desac::learner::internal
