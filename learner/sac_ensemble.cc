// SAC's critics: scalar Q networks, the target through the lowest target
// critic (clipped double-Q; with one critic, the paper's SAC, that critic),
// MSE to it, and for the actor, per sample, the lowest critic.
#include "learner/critic_ensemble.h"
#include "learner/losses.h"

namespace desac::learner::internal {
namespace {

using model::internal::SacCritic;
using torch::Tensor;

class SacEnsemble : public CriticEnsemble {
 public:
  SacEnsemble(const LearnerOptions& options, ShardPool& pool) : CriticEnsemble(options, pool) {
    for (int i = 0; i < options.network.critics; ++i) {
      critics_.emplace_back(options.network);
      targets_.emplace_back(options.network);
      Add(critics_.back().ptr(), targets_.back().ptr());
    }
  }

  CriticTargets Targets(const BatchTensors& b, model::internal::Actor& actor, at::Generator& generator, double alpha,
                        UpdateProbe* probe) override {
    torch::NoGradGuard no_grad;
    const model::internal::PolicySample next = SamplePolicy(actor, b.next_obs, generator);
    std::vector<Tensor> qt(size());
    ForEachCritic([&](int i) {
      torch::NoGradGuard worker_no_grad;
      qt[i] = targets_[i]->forward(b.next_obs, next.action);
    });
    CriticTargets t;
    t.y = SacTarget(b.reward, b.not_done, torch::stack(qt), next.log_prob, alpha, options_.gamma);
    if (probe) {
      probe->next_actions = ToVector(next.action);
      probe->next_log_pi = ToVector(next.log_prob);
      probe->target = ToVector(t.y);
    }
    return t;
  }

  std::optional<double> Step(const BatchTensors& b, const Tensor& y, uint64_t /*update*/) override {
    return StepEach([&](int i) { return torch::mse_loss(critics_[i]->forward(b.obs, b.act), y); });
  }

  ActorTerm AtAction(const BatchTensors& b, const Tensor& action, at::Generator& /*generator*/,
                     UpdateProbe* /*probe*/) override {
    const auto [q, dq] =
        GradientsAt(action, [&](int i, const Tensor& leaf) { return critics_[i]->forward(b.obs, leaf).squeeze(1); });
    // The gradient of min_i Q_i is the gradient of the critic that is lowest
    // (the first on ties) for each sample: row b of dQ_i/da [B, A] for that i.
    const auto [min_q, argmin] = torch::stack(q).min(0);  // [B]
    const Tensor stacked = torch::stack(dq);              // [N, B, A]
    const Tensor rows = argmin.view({1, -1, 1}).expand({1, stacked.size(1), stacked.size(2)});
    return {min_q, stacked.gather(0, rows).squeeze(0)};
  }

 private:
  std::vector<SacCritic> critics_, targets_;
};

}  // namespace

std::unique_ptr<CriticEnsemble> MakeSacEnsemble(const LearnerOptions& options, ShardPool& pool) {
  return std::make_unique<SacEnsemble>(options, pool);
}

}  // namespace desac::learner::internal
