// A trained agent for inference: the policy, and for DESAC the critics that
// give its epistemic and aleatoric uncertainty. Used by actors (batched
// actions), evaluation, throttling and the uncertainty maps.
//
// Not thread-safe: give each thread its own Agent. Torch stays inside.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "model/model_options.h"
#include "model/weights.h"

namespace desac::model {

// Sets torch's intra-op threads for the calling thread (call it where a
// thread that runs agents is created).
void SetTorchThreads(int threads);
// Torch's intra-op threads of the calling thread.
int TorchThreads();

class Agent {
 public:
  ~Agent();

  // An actor with untrained weights and no critics; weights come from
  // SetPolicyWeights. `seed` names the stream of its stochastic actions.
  static absl::StatusOr<std::unique_ptr<Agent>> Create(const NetworkOptions& options, uint64_t seed);
  // Actor and online critics from a learner checkpoint. NotFound if the file is
  // missing, InvalidArgument if it is not a checkpoint.
  static absl::StatusOr<std::unique_ptr<Agent>> Load(const std::string& checkpoint_path, uint64_t seed);

  // Replaces the actor's weights (names and shapes must match).
  absl::Status SetPolicyWeights(const WeightsSnapshot& weights);
  int64_t policy_version() const;

  // actions [n, action_size] for observations [n, observation_size]: tanh(mu) when deterministic, else a
  // sample from the tanh-Gaussian policy.
  void Act(const float* observations, int64_t n, bool deterministic, float* actions);
  // Restarts the stream of stochastic actions at `seed`.
  void Reseed(uint64_t seed);

  // Whether Uncertainty() works: a DESAC agent loaded from a checkpoint.
  bool has_uncertainty() const;
  // u_e [n] and u_a [n] of ALGORITHM.md at (observations [n, observation_size],
  // actions [n, action_size]) from the
  // online critics with midpoint taus (k + 0.5) / K, K being the checkpoint's
  // quantile count. FailedPrecondition without quantile critics.
  absl::Status Uncertainty(const float* observations, const float* actions, int64_t n, float* epistemic,
                           float* aleatoric);

  const NetworkOptions& options() const;

  // Writes the deterministic policy, obs [B, observation_size] -> tanh(mu)
  // [B, action_size], as a TorchScript module that Python's torch.jit.load
  // (and torch::jit::load) run without this project. Unavailable if the file cannot be written.
  absl::Status ExportTorchScript(const std::string& path) const;

 private:
  struct Impl;
  explicit Agent(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::model
