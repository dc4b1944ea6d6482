// The critics of one algorithm behind one interface: ALGORITHM.md's steps 1-5
// and 8, and the critics' part of step 6, each critic's work on the worker that
// owns it (critic i on worker i mod W). The quantile ensemble (DESAC, with the
// fused IQN head) and the SAC critics implement it; the Learner runs the actor,
// the temperature and the order of the steps. Internal to desac_learner: torch
// inside.
#pragma once

#include <torch/torch.h>

#include <functional>
#include <initializer_list>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "learner/learner.h"
#include "learner/shard_pool.h"
#include "model/networks.h"

namespace desac::learner::internal {

// A batch as tensors: observations [B, D], actions [B, A], rewards [B, 1], next
// observations [B, D], [B, 1] (1 - terminated); D and A are the spec's sizes.
struct BatchTensors {
  torch::Tensor obs, act, reward, next_obs, not_done;
};

// Step 4's target and what the update reports of it.
struct CriticTargets {
  torch::Tensor y;  // [B, K'] (quantile critics) or [B, 1]
  double epistemic_mean = 0, aleatoric_mean = 0;
};

// The critics' term of the actor's loss at a^: Q(s, a^) [B] and dQ/da^ [B, A].
struct ActorTerm {
  torch::Tensor q, dq_da;
};

std::unique_ptr<torch::optim::Adam> MakeAdam(std::vector<torch::Tensor> params, double lr, double eps);

class CriticEnsemble {
 public:
  virtual ~CriticEnsemble() = default;

  // Steps 1-4, without gradients: a' ~ pi(s') and the ensemble's own draws
  // from `generator`, then y from the target critics.
  virtual CriticTargets Targets(const BatchTensors& b, model::internal::Actor& actor, at::Generator& generator,
                                double alpha, UpdateProbe* probe) = 0;
  // Step 5: one Adam step of each critic against y, critic i drawing from
  // its own stream for update `update`; returns the mean loss over critics,
  // or nullopt, with no critic changed, if a loss or a gradient is not finite.
  virtual std::optional<double> Step(const BatchTensors& b, const torch::Tensor& y, uint64_t update) = 0;
  // Step 6's critic part at the actor's sample a^, the critics frozen; draws
  // what it needs (DESAC: the CVaR taus) from `generator`.
  virtual ActorTerm AtAction(const BatchTensors& b, const torch::Tensor& action, at::Generator& generator,
                             UpdateProbe* probe) = 0;
  // Step 8: every target moves tau of the way to its critic.
  void SoftUpdateTargets();

  int size() const { return static_cast<int>(online_.size()); }
  torch::nn::Module& critic(int i, bool target) { return target ? *target_[i] : *online_[i]; }
  const torch::nn::Module& critic(int i, bool target) const { return target ? *target_[i] : *online_[i]; }
  torch::optim::Optimizer& optimizer(int i) { return *optimizers_[i]; }

 protected:
  CriticEnsemble(const LearnerOptions& options, ShardPool& pool) : options_(options), pool_(pool) {}

  // Registers critic i: its target starts as a frozen copy; its Adam optimiser.
  void Add(std::shared_ptr<torch::nn::Module> online, std::shared_ptr<torch::nn::Module> target);
  // job(i) for every critic, each on the worker that owns it.
  void ForEachCritic(const std::function<void(int)>& job);
  // One Adam step per critic on loss_of(i); the mean loss, summed in a fixed
  // order. Every loss and gradient is computed before any critic steps, so
  // that a non-finite one (nullopt) leaves them all as they were.
  std::optional<double> StepEach(const std::function<torch::Tensor(int)>& loss_of);
  // Each critic's q_of(i, leaf) at a detached leaf = action and its gradient
  // there, so the critics' weights get no gradient from the actor's loss.
  std::pair<std::vector<torch::Tensor>, std::vector<torch::Tensor>> GradientsAt(
      const torch::Tensor& action, const std::function<torch::Tensor(int, const torch::Tensor&)>& q_of);

  const LearnerOptions& options_;
  ShardPool& pool_;

 private:
  std::vector<std::shared_ptr<torch::nn::Module>> online_, target_;
  std::vector<std::unique_ptr<torch::optim::Adam>> optimizers_;
};

// The ensemble of options.network.algo, its critics created in the order
// critic 0, target 0, critic 1, ... from torch's current seed.
std::unique_ptr<CriticEnsemble> MakeQuantileEnsemble(const LearnerOptions& options, ShardPool& pool);
std::unique_ptr<CriticEnsemble> MakeSacEnsemble(const LearnerOptions& options, ShardPool& pool);

std::vector<float> ToVector(const torch::Tensor& t);
// Whether every value of every defined tensor is finite.
bool AllFinite(const std::vector<torch::Tensor>& tensors);
// The gradients of a module's parameters (undefined where there is none).
std::vector<torch::Tensor> Gradients(const torch::nn::Module& module);
// A generator seeded from the coordinates of its stream (ALGORITHM.md "Sharding").
at::Generator StreamGenerator(std::initializer_list<uint64_t> coordinates);

}  // namespace desac::learner::internal
