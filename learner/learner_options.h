// Every field of ALGORITHM.md's table, with its defaults (the paper's Table 2,
// then the gaps it leaves). No torch.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "common/option_table.h"
#include "model/model_options.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::learner {

// Where DESAC's intrinsic terms u_e, u_a are computed: at (s', a') from the
// target critics' Zt, which the target needs anyway (next), or at (s, a) from
// the online critics at the same target taus, as the paper writes them
// (current; one more forward pass per critic).
enum class IntrinsicAt { kNext, kCurrent };
std::string_view IntrinsicAtName(IntrinsicAt at);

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

// The table of LearnerOptions (common/option_table.h): f(info, field) for
// every field but reference_critic, in JSON order. A field with a flag is also
// a flag of `desac train` and `desac learner`.
template <typename F>
void ForEachLearnerOption(LearnerOptions& o, F&& f) {
  using common::OptionInfo;
  constexpr double kNoMax = std::numeric_limits<double>::infinity();
  std::vector<std::pair<std::string, model::Algo>> algos;
  for (const model::AlgoInfo& a : model::Algorithms()) algos.emplace_back(a.name, a.algo);
  f(OptionInfo{"algo", "--algo", "Algorithm"}, common::Choice<model::Algo>{o.network.algo, algos});
  f(OptionInfo{"critics", "--critics", "Critics in the ensemble, N", 1, 64}, o.network.critics);
  f(OptionInfo{"hidden", nullptr, nullptr, 1, 1 << 16}, o.network.hidden);
  f(OptionInfo{"layers", nullptr, nullptr, 1, 64}, o.network.layers);
  f(OptionInfo{"embedding", nullptr, nullptr, 1, 1 << 16}, o.network.embedding);
  f(OptionInfo{"quantiles", nullptr, nullptr, 1, 1 << 16}, o.quantiles);
  f(OptionInfo{"target_quantiles", nullptr, nullptr, 1, 1 << 16}, o.target_quantiles);
  f(OptionInfo{"gamma", nullptr, nullptr, 0, 1}, o.gamma);
  f(OptionInfo{"tau", nullptr, nullptr, 0, 1, /*min_open=*/true}, o.tau);
  f(OptionInfo{"actor_lr", nullptr, nullptr, 0, kNoMax, true}, o.actor_lr);
  f(OptionInfo{"critic_lr", nullptr, nullptr, 0, kNoMax, true}, o.critic_lr);
  f(OptionInfo{"alpha_lr", nullptr, nullptr, 0}, o.alpha_lr);
  f(OptionInfo{"adam_eps", nullptr, nullptr, 0, kNoMax, true}, o.adam_eps);
  f(OptionInfo{"initial_alpha", nullptr, nullptr, 0, kNoMax, true}, o.initial_alpha);
  f(OptionInfo{"target_entropy"}, o.target_entropy);
  f(OptionInfo{"beta", "--beta", "CVaR level beta (DESAC)", 0, 1, true}, o.beta);
  f(OptionInfo{"epistemic_weight", "--epistemic-weight", "Intrinsic reward weight w_e (DESAC)"}, o.epistemic_weight);
  f(OptionInfo{"aleatoric_weight", "--aleatoric-weight", "Intrinsic reward weight w_a (DESAC)"}, o.aleatoric_weight);
  f(OptionInfo{"intrinsic_at", "--intrinsic-at",
               "Where u_e, u_a are computed (DESAC): next = (s', a') from the target critics, current = (s, a) from "
               "the online critics, as the paper writes them"},
    common::Choice<IntrinsicAt>{o.intrinsic_at, {{"next", IntrinsicAt::kNext}, {"current", IntrinsicAt::kCurrent}}});
  f(OptionInfo{"mask_intrinsic_on_terminal", "--mask-intrinsic-on-terminal",
               "No intrinsic terms on terminal transitions (DESAC)"},
    o.mask_intrinsic_on_terminal);
  f(OptionInfo{"huber_kappa", nullptr, nullptr, 0}, o.huber_kappa);
  f(OptionInfo{"batch_size", nullptr, nullptr, 1, 1 << 24}, o.batch_size);
  f(OptionInfo{"seed", "--seed", "Seed of networks, actors and replay"}, o.seed);
  f(OptionInfo{"workers", "--threads", "Learner worker threads W (default min(N, cores))", 0, 256, false,
               /*with_resume=*/true},
    o.workers);
}

void to_json(nlohmann::json& j, const LearnerOptions& o);
// Unknown keys are an error, so a typo in a config file is not silently ignored.
absl::Status FromJson(const nlohmann::json& j, LearnerOptions* o);

}  // namespace desac::learner
