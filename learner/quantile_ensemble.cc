// DESAC's ensemble of IQN quantile critics: distributional targets with the
// epistemic and aleatoric intrinsic terms, the quantile loss, and the CVaR_beta
// of the ensemble mean for the actor. The fused IQN head (model/iqn_head) runs
// every critic pass unless options.reference_critic asks for the LibTorch graph.
#include "learner/critic_ensemble.h"
#include "learner/losses.h"
#include "model/iqn_head.h"

namespace desac::learner::internal {
namespace {

using model::internal::QuantileCritic;
using torch::Tensor;

constexpr uint64_t kCriticStream = 0x637269746963ULL;

class QuantileEnsemble : public CriticEnsemble {
 public:
  QuantileEnsemble(const LearnerOptions& options, ShardPool& pool) : CriticEnsemble(options, pool) {
    for (int i = 0; i < options.network.critics; ++i) {
      critics_.emplace_back(options.network);
      targets_.emplace_back(options.network);
      Add(critics_.back().ptr(), targets_.back().ptr());
    }
    heads_.resize(options.network.critics);
  }

  CriticTargets Targets(const BatchTensors& b, model::internal::Actor& actor, at::Generator& generator, double alpha,
                        UpdateProbe* probe) override {
    torch::NoGradGuard no_grad;
    const LearnerOptions& o = options_;
    const model::internal::PolicySample next = SamplePolicy(actor, b.next_obs, generator);
    // The same target taus for every critic, so their spread compares like levels.
    const Tensor taus = at::rand({o.batch_size, o.target_quantiles}, generator);
    const Tensor features = fused() ? Tensor() : model::internal::CosineFeatures(taus, o.network.embedding);
    const bool at_current = o.intrinsic_at == IntrinsicAt::kCurrent;
    std::vector<Tensor> zt(size()), z_current(at_current ? size() : 0);
    ForEachCritic([&](int i) {
      torch::NoGradGuard worker_no_grad;
      zt[i] = fused() ? targets_[i]->FusedForward(b.next_obs, next.action, taus, heads_[i])
                      : targets_[i]->forward(b.next_obs, next.action, features);
      if (at_current) {
        z_current[i] = fused() ? critics_[i]->FusedForward(b.obs, b.act, taus, heads_[i])
                               : critics_[i]->forward(b.obs, b.act, features);
      }
    });
    const Tensor stacked = torch::stack(zt);  // [N, B, K']
    const Tensor uncertain = at_current ? torch::stack(z_current) : stacked;
    const Tensor ue = model::internal::EpistemicUncertainty(uncertain).unsqueeze(1);  // [B, 1]
    const Tensor ua = model::internal::AleatoricUncertainty(uncertain).unsqueeze(1);
    const bool mask = o.mask_intrinsic_on_terminal;
    CriticTargets t;
    t.y =
        DistributionalTarget(b.reward, b.not_done, stacked, next.log_prob, alpha, o.gamma, mask ? ue * b.not_done : ue,
                             mask ? ua * b.not_done : ua, o.epistemic_weight, o.aleatoric_weight);
    t.epistemic_mean = ue.mean().item<double>();
    t.aleatoric_mean = ua.mean().item<double>();
    if (probe) {
      probe->next_actions = ToVector(next.action);
      probe->next_log_pi = ToVector(next.log_prob);
      probe->target_taus = ToVector(taus);
      probe->target = ToVector(t.y);
    }
    return t;
  }

  std::optional<double> Step(const BatchTensors& b, const Tensor& y, uint64_t update) override {
    const LearnerOptions& o = options_;
    return StepEach([&](int i) {
      at::Generator g = StreamGenerator({o.seed, kCriticStream, static_cast<uint64_t>(i), update});
      const Tensor taus = at::rand({o.batch_size, o.quantiles}, g);
      if (fused()) return critics_[i]->FusedQuantileLoss(b.obs, b.act, taus, y, o.huber_kappa, heads_[i]);
      const Tensor z = critics_[i]->forward(b.obs, b.act, model::internal::CosineFeatures(taus, o.network.embedding));
      return QuantileLoss(z, taus, y, o.huber_kappa);
    });
  }

  // Q(s, a^) = (1/N) sum_i mean_k Z_i(s, a^, beta tau^).
  ActorTerm AtAction(const BatchTensors& b, const Tensor& action, at::Generator& generator,
                     UpdateProbe* probe) override {
    const LearnerOptions& o = options_;
    const Tensor taus = CvarTaus(o.batch_size, o.quantiles, o.beta, generator);
    if (probe) probe->actor_taus = ToVector(taus);
    const Tensor features = fused() ? Tensor() : model::internal::CosineFeatures(taus, o.network.embedding);
    auto [q, dq] = GradientsAt(action, [&](int i, const Tensor& leaf) {
      return fused() ? critics_[i]->FusedMeanQ(b.obs, leaf, taus, heads_[i])
                     : critics_[i]->forward(b.obs, leaf, features).mean(1);
    });
    Tensor dq_sum = dq[0];
    for (int i = 1; i < size(); ++i) dq_sum = dq_sum + dq[i];  // fixed order: same bits for every W
    return {torch::stack(q).mean(0), dq_sum / size()};
  }

 private:
  bool fused() const { return !options_.reference_critic; }

  std::vector<QuantileCritic> critics_, targets_;
  std::vector<model::IqnHead> heads_;  // the fused head's scratch, one per critic (its owner's)
};

}  // namespace

std::unique_ptr<CriticEnsemble> MakeQuantileEnsemble(const LearnerOptions& options, ShardPool& pool) {
  return std::make_unique<QuantileEnsemble>(options, pool);
}

}  // namespace desac::learner::internal
