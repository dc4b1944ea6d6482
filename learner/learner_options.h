// Every field of ALGORITHM.md's table, with its defaults (the paper's Table 2,
// then the gaps it leaves). No torch.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "model/model_options.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::learner {

// Where DESAC's intrinsic terms u_e, u_a are computed: at (s', a') from the
// target critics' Zt, which the target needs anyway (next), or at (s, a) from
// the online critics at the same target taus, as the paper writes them
// (current; one more forward pass per critic).
enum class IntrinsicAt { kNext, kCurrent };
std::string_view IntrinsicAtName(IntrinsicAt at);
absl::StatusOr<IntrinsicAt> ParseIntrinsicAt(std::string_view name);

struct LearnerOptions {
  model::NetworkOptions network;
  // Predicted quantiles K and target quantiles K' of each quantile critic.
  int quantiles = 32;
  int target_quantiles = 32;
  double gamma = 0.995;
  // Soft-update rate of the target critics.
  double tau = 0.005;
  double actor_lr = 2e-5;
  double critic_lr = 1e-4;
  double alpha_lr = 1e-5;
  double adam_eps = 1e-8;
  // Entropy temperature at the start; 0.1, not 1: at 1 the entropy bonus over
  // the discount horizon outweighs the target reward and the agent loiters.
  double initial_alpha = 0.1;
  double target_entropy = -1.0;  // -(action size)
  // CVaR level: the actor maximises the mean of the lowest beta of the return
  // distribution (1 = the mean).
  double beta = 0.7;
  // Intrinsic reward weights on u_e and u_a in the target (DESAC). u_a, a
  // variance of returns of scale 100, reaches ~1,000: at w_a = -1e-3 the penalty
  // (-1 a step) outweighs the distance reward 20x and the agent learns to loiter.
  double epistemic_weight = 1e-4;
  double aleatoric_weight = -1e-5;
  IntrinsicAt intrinsic_at = IntrinsicAt::kNext;
  // Drop the intrinsic terms on terminal transitions (a timeout is not one).
  bool mask_intrinsic_on_terminal = false;
  // Quantile loss: 0 = pinball, > 0 = Huber with this kappa, divided by kappa.
  double huber_kappa = 0.0;
  int batch_size = 256;
  uint64_t seed = 1;
  // Worker threads W; critic i is owned by worker i mod W. 0 = min(N, cores).
  // Each worker runs torch on one thread, so W is the update's parallelism and
  // results do not depend on it.
  int workers = 0;
  // DESAC's critics on the LibTorch graph instead of the fused head
  // (model/iqn_head.h): the reference that tests and benchmarks compare with.
  // Not saved in checkpoints or read from JSON.
  bool reference_critic = false;

  absl::Status Validate() const;
  // W after resolving the 0 default.
  int ResolvedWorkers() const;
};

void to_json(nlohmann::json& j, const LearnerOptions& o);
// Unknown keys are an error, so a typo in a config file is not silently ignored.
absl::Status FromJson(const nlohmann::json& j, LearnerOptions* o);

}  // namespace desac::learner
