// One actor's share of the work: K environments stepped together with
// one batched policy pass per step, each transition stamped with the weights
// version that chose it. The actor threads of `desac train` and the `desac
// actor` process both drive one, so both produce the same streams for the
// same seed and id. The policy runs in Eigen (model::EigenPolicy) with its
// own noise stream: an actor never touches LibTorch.
//
// Not thread-safe: one thread drives an ActorCore.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "common/random.h"
#include "env/batch_env.h"
#include "env/registry.h"
#include "env/rollout.h"
#include "model/eigen_policy.h"
#include "model/weights.h"
#include "replay/transitions.h"

namespace desac::actor {

// Deterministic evaluation episodes the learner asks for (an environment it
// cannot step itself): see ActorCore::Evaluate.
struct EvaluationRequest {
  int64_t id = 0;  // > 0, names the request (the learner draws it at random)
  int64_t episodes = 0;
  uint64_t seed = 0;
  bool operator==(const EvaluationRequest& o) const { return id == o.id && episodes == o.episodes && seed == o.seed; }
};

struct ActorCoreOptions {
  model::NetworkOptions network;  // sized as the environment's spec
  env::EnvOptions env;            // its parameters come with each policy
  int envs = 16;                  // K
  // The run's seed and this actor's id name the env, policy and warm-up streams.
  uint64_t seed = 1;
  int id = 0;
  // A fixed cost per env step (microseconds), to emulate a costly simulator
  // such as the paper's Unity environment. 0 = none. Busy: it takes a core,
  // like a simulator in this process; sleeping: it does not, like one that
  // runs elsewhere (a GPU, another machine).
  double env_step_cost_us = 0.0;
  bool env_step_cost_sleeps = false;

  absl::Status Validate() const;
  // All but the network, which a remote actor learns from the learner, and,
  // unless `registry_env`, the environment (made elsewhere).
  absl::Status ValidateAllButNetwork(bool registry_env = true) const;
};

class ActorCore {
 public:
  // InvalidArgument if `options` fail Validate().
  static absl::StatusOr<std::unique_ptr<ActorCore>> Create(const ActorCoreOptions& options);
  // Over environments made elsewhere (a Python one): options.env is not used
  // and `envs` must hold options.envs environments of the network's sizes.
  static absl::StatusOr<std::unique_ptr<ActorCore>> Create(const ActorCoreOptions& options,
                                                           std::unique_ptr<env::BatchEnv> envs);

  // Acts with `weights` in environments with `parameters` from the next step
  // on. InvalidArgument (nothing changed) if the tensors do not fit the
  // network or the environment refuses the parameters.
  absl::Status SetPolicy(const model::WeightsSnapshot& weights, const EnvParameters& parameters);

  // Steps every env once: uniform random actions when random_actions (the
  // warm-up) or before the first SetPolicy, else samples of the policy,
  // tanh(mu + exp(log_std) z) with z from the actor's own normal stream.
  // Appends K transitions to *chunk (versioned with the policy's version, 0
  // before any) and the episodes that ended to *ended; the environments'
  // error, appending nothing, if their step failed.
  absl::Status Step(bool random_actions, replay::Transitions* chunk, std::vector<env::EpisodeRecord>* ended);

  // Flies request.episodes episodes with the deterministic policy tanh(mu)
  // (no transitions kept): rounds of K, round r from envs Reset(seed + r K)
  // and stepped until each has ended once; episode r K + i is environment
  // i's of round r, the rounds' surplus flown and not kept. Then the
  // environments restart for training from a seed of (run seed, id,
  // request id). FailedPrecondition before any SetPolicy; the environments'
  // error (Unimplemented for ones that cannot be reset with a seed).
  absl::Status Evaluate(const EvaluationRequest& request, std::vector<env::EpisodeRecord>* episodes);

  int64_t policy_version() const { return policy_ ? policy_->version() : 0; }
  const EnvSpec& spec() const { return envs_->spec(); }
  int envs() const { return options_.envs; }

 private:
  ActorCore(const ActorCoreOptions& options, std::unique_ptr<env::BatchEnv> envs);

  const ActorCoreOptions options_;
  std::optional<model::EigenPolicy> policy_;
  std::unique_ptr<env::BatchEnv> envs_;
  common::Random warmup_random_, noise_random_;
  std::vector<float> actions_, observations_, noise_;
};

}  // namespace desac::actor
