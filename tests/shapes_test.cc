// Every algorithm on every environment shape: SAC (twin and one critic) and
// DESAC with observation sizes 1 to 64 and action sizes 1 to 16 update with
// finite losses, their actor's gradient equals central finite differences of
// the actor's loss (computed here in double, from the learner's parameters and
// the update's own draws), checkpoints round-trip, and the actor's three
// forward passes (LibTorch's Agent, the Eigen policy, the TorchScript export)
// act alike.
#include <torch/script.h>
#include <torch/torch.h>

#include <cmath>
#include <string>
#include <vector>

#include "fmt/format.h"
#include "gtest/gtest.h"
#include "learner/learner.h"
#include "model/agent.h"
#include "model/eigen_policy.h"
#include "model/networks.h"
#include "tests/support/random_transitions.h"

namespace desac::learner {
namespace {

using torch::Tensor;

struct ShapeCase {
  model::Algo algo;
  int critics;
  int observation_size, action_size;
};

std::string CaseName(const ShapeCase& c) {
  return fmt::format("{}{}_obs{}_act{}", model::AlgoName(c.algo), c.critics, c.observation_size, c.action_size);
}

LearnerOptions ShapeOptions(const ShapeCase& c) {
  LearnerOptions o;
  o.network.algo = c.algo;
  o.network.critics = c.critics;
  o.network.observation_size = c.observation_size;
  o.network.action_size = c.action_size;
  o.network.hidden = 32;  // a multiple of the fused head's vector width
  o.batch_size = 32;
  o.quantiles = 8;
  o.target_quantiles = 6;
  o.actor_lr = o.critic_lr = o.alpha_lr = 1e-3;
  o.target_entropy = -c.action_size;
  o.seed = 17;
  return o;
}

EnvSpec SpecOf(const ShapeCase& c) { return {"shape", c.observation_size, c.action_size}; }

// A module of `options`' shape holding `flat` (the learner's parameter order), in double.
template <typename Module>
Module Double(const model::NetworkOptions& options, const std::vector<float>& flat) {
  Module m(options);
  torch::NoGradGuard no_grad;
  size_t at = 0;
  for (Tensor& p : m->parameters()) {
    const int64_t n = p.numel();
    EXPECT_LE(at + n, flat.size());
    p.copy_(torch::from_blob(const_cast<float*>(flat.data() + at), p.sizes(), torch::kFloat32));
    at += n;
  }
  EXPECT_EQ(at, flat.size());
  m->to(torch::kFloat64);
  return m;
}

Tensor AsDouble(const std::vector<float>& v, std::vector<int64_t> shape) {
  return torch::tensor(v, torch::kFloat64).reshape(shape);
}

// ALGORITHM.md step 6's loss, L = mean_b(alpha log pi(a^ | s) - Q(s, a^)) with
// a^ = tanh(mu + std eps), written out with the naive tanh-Gaussian density
// (finite at these draws): SAC's Q the lowest critic per sample, DESAC's the
// mean over critics and the recorded CVaR taus.
class ActorLoss {
 public:
  ActorLoss(const LearnerOptions& o, const Learner& l, const replay::Transitions& batch, const UpdateProbe& probe)
      : options_(o), alpha_(probe.alpha) {
    const int64_t b = o.batch_size, a = o.network.action_size;
    obs_ = AsDouble(batch.observations, {b, o.network.observation_size});
    noise_ = AsDouble(probe.actor_noise, {b, a});
    for (int i = 0; i < o.network.critics; ++i) {
      const std::vector<float> flat = l.CriticParameters(i, /*target=*/false);
      if (o.network.algo == model::Algo::kDesac) {
        quantile_.push_back(Double<model::internal::QuantileCritic>(o.network, flat));
      } else {
        sac_.push_back(Double<model::internal::SacCritic>(o.network, flat));
      }
    }
    if (!quantile_.empty()) {
      features_ = model::internal::CosineFeatures(AsDouble(probe.actor_taus, {b, o.quantiles}), o.network.embedding);
    }
  }

  double operator()(model::internal::Actor& actor) {
    torch::NoGradGuard no_grad;
    auto [mu, log_std] = actor->forward(obs_);
    const Tensor u = mu + torch::exp(log_std) * noise_;
    const Tensor action = torch::tanh(u);
    const Tensor log_pi =
        (-0.5 * noise_ * noise_ - log_std - 0.5 * std::log(2 * M_PI) - torch::log(1 - action * action)).sum(1);
    Tensor q;
    if (quantile_.empty()) {
      std::vector<Tensor> each;
      for (auto& c : sac_) each.push_back(c->forward(obs_, action).squeeze(1));
      q = std::get<0>(torch::stack(each).min(0));
    } else {
      q = torch::zeros_like(log_pi);
      for (auto& c : quantile_) q = q + c->forward(obs_, action, features_).mean(1);
      q = q / static_cast<double>(quantile_.size());
    }
    return (alpha_ * log_pi - q).mean().item<double>();
  }

 private:
  const LearnerOptions& options_;
  double alpha_;
  Tensor obs_, noise_, features_;
  std::vector<model::internal::SacCritic> sac_;
  std::vector<model::internal::QuantileCritic> quantile_;
};

class Shapes : public ::testing::TestWithParam<ShapeCase> {};

TEST_P(Shapes, UpdatesAreFiniteAndTheActorGradientIsTheFiniteDifference) {
  const ShapeCase c = GetParam();
  const LearnerOptions o = ShapeOptions(c);
  std::unique_ptr<Learner> l = *Learner::Create(o);
  for (int u = 0; u < 3; ++u) {
    const absl::StatusOr<UpdateReport> r = l->Update(testing::RandomTransitions(32, 10 + u, SpecOf(c)));
    ASSERT_TRUE(r.ok()) << r.status();
    for (double v : {r->critic_loss, r->actor_loss, r->q_mean, r->log_pi_mean, r->alpha}) EXPECT_TRUE(std::isfinite(v));
  }
  // Steps 6-7 alone, so that the critics the gradient went through stay as they are.
  const std::vector<float> before = l->ActorParameters();
  const replay::Transitions batch = testing::RandomTransitions(32, 99, SpecOf(c));
  UpdateProbe probe;
  ASSERT_TRUE(l->Update(batch, UpdateScope::kActorOnly, &probe).ok());
  ASSERT_EQ(probe.actor_noise.size(), 32u * c.action_size);
  ASSERT_EQ(probe.actor_gradient.size(), before.size());

  ActorLoss loss(o, *l, batch, probe);
  model::internal::Actor actor = Double<model::internal::Actor>(o.network, before);
  std::vector<Tensor> params = actor->parameters();
  // Every head bias (mu and log_std of each action component) and 64 weights
  // spread over every layer.
  std::vector<int64_t> checked;
  const int64_t total = static_cast<int64_t>(before.size()), head_bias = 2 * c.action_size;
  for (int64_t k = total - head_bias; k < total; ++k) checked.push_back(k);
  for (int64_t k = 0; k < 64; ++k) checked.push_back(k * (total - head_bias) / 64);
  // Small, so that few ReLUs switch within the step (at 1e-4 some did: errors of 0.5%).
  constexpr double kStep = 1e-6;
  double worst = 0, scale = 1e-12;
  for (int64_t k : checked) {
    // Parameter k of the flat vector: find its tensor.
    int64_t offset = k;
    size_t t = 0;
    while (offset >= params[t].numel()) offset -= params[t++].numel();
    double* x = params[t].data_ptr<double>() + offset;
    const double saved = *x;
    *x = saved + kStep;
    const double up = loss(actor);
    *x = saved - kStep;
    const double down = loss(actor);
    *x = saved;
    const double fd = (up - down) / (2 * kStep);
    worst = std::max(worst, std::fabs(fd - probe.actor_gradient[k]));
    scale = std::max(scale, std::fabs(fd));
  }
  // Float gradients against double differences: within 3.5e-7 of the largest
  // here (the property in --gtest_output=xml); a gradient of the wrong critic
  // or action component is off by O(1).
  RecordProperty("relative_error", fmt::format("{:.3g}", worst / scale));
  EXPECT_LE(worst / scale, 1e-4) << "largest |dL/dtheta| " << scale;
}

TEST_P(Shapes, CheckpointsRoundTripAndEveryForwardPassActsAlike) {
  const ShapeCase c = GetParam();
  const LearnerOptions o = ShapeOptions(c);
  std::unique_ptr<Learner> l = *Learner::Create(o);
  ASSERT_TRUE(l->Update(testing::RandomTransitions(32, 1, SpecOf(c))).ok());
  const std::string path = ::testing::TempDir() + CaseName(c) + ".pt";
  ASSERT_TRUE(l->Save(path, "{}").ok());
  const model::WeightsSnapshot saved_weights = l->PolicyWeights();
  const std::vector<float> saved_actor = l->ActorParameters();
  std::unique_ptr<Learner> loaded = *Learner::Load(path, {});
  EXPECT_EQ(loaded->ActorParameters(), l->ActorParameters());
  for (int i = 0; i < c.critics; ++i) {
    EXPECT_EQ(loaded->CriticParameters(i, true), l->CriticParameters(i, true));
  }
  const replay::Transitions next = testing::RandomTransitions(32, 2, SpecOf(c));
  ASSERT_TRUE(l->Update(next).ok());
  ASSERT_TRUE(loaded->Update(next).ok());
  EXPECT_EQ(loaded->ActorParameters(), l->ActorParameters());  // the optimisers came back too

  // The saved policy, three ways, on 7 observations.
  const int64_t n = 7, a = c.action_size;
  const replay::Transitions probe = testing::RandomTransitions(n, 3, SpecOf(c));
  std::unique_ptr<model::Agent> agent = *model::Agent::Load(path, 1);
  std::vector<float> torch_actions(n * a);
  agent->Act(probe.observations.data(), n, /*deterministic=*/true, torch_actions.data());

  model::EigenPolicy eigen = *model::EigenPolicy::FromWeights(o.network, saved_weights);
  std::vector<float> eigen_actions(n * a);
  eigen.ActDeterministic(probe.observations.data(), n, eigen_actions.data());

  const std::string exported = ::testing::TempDir() + CaseName(c) + "_policy.pt";
  ASSERT_TRUE(agent->ExportTorchScript(exported).ok());
  torch::jit::Module script = torch::jit::load(exported);
  const Tensor obs = torch::from_blob(const_cast<float*>(probe.observations.data()), {n, c.observation_size});
  const Tensor scripted = script.forward({obs}).toTensor().contiguous();
  ASSERT_EQ(scripted.sizes(), (std::vector<int64_t>{n, a}));
  for (int64_t k = 0; k < n * a; ++k) {
    EXPECT_NEAR(eigen_actions[k], torch_actions[k], 1e-5) << "value " << k;
    EXPECT_NEAR(scripted.data_ptr<float>()[k], torch_actions[k], 1e-6) << "value " << k;
    EXPECT_LE(std::fabs(torch_actions[k]), 1.0f);
  }
  // A sample: tanh(mu + std eps) through Eigen equals the double formula on the learner's actor.
  std::vector<float> noise(n * a), sampled(n * a);
  for (int64_t k = 0; k < n * a; ++k) noise[k] = static_cast<float>(std::sin(1.0 + k));
  eigen.ActWithNoise(probe.observations.data(), noise.data(), n, sampled.data());
  model::internal::Actor reference = Double<model::internal::Actor>(o.network, saved_actor);
  {
    torch::NoGradGuard no_grad;
    auto [mu, log_std] = reference->forward(obs.to(torch::kFloat64));
    const Tensor expected = torch::tanh(mu + torch::exp(log_std) * AsDouble(noise, {n, a})).contiguous();
    for (int64_t k = 0; k < n * a; ++k) EXPECT_NEAR(sampled[k], expected.data_ptr<double>()[k], 1e-5) << k;
  }
  if (c.algo == model::Algo::kDesac) {
    std::vector<float> ue(n, -1), ua(n, -1);
    ASSERT_TRUE(agent->Uncertainty(probe.observations.data(), torch_actions.data(), n, ue.data(), ua.data()).ok());
    for (int64_t i = 0; i < n; ++i) {
      EXPECT_GT(ue[i], 0.0f);  // two differently initialised critics disagree
      EXPECT_GE(ua[i], 0.0f);
    }
  }
}

std::vector<ShapeCase> AllCases() {
  std::vector<ShapeCase> cases;
  for (const auto& [algo, critics] :
       {std::pair{model::Algo::kSac, 2}, {model::Algo::kSac, 1}, {model::Algo::kDesac, 2}}) {
    for (const auto& [d, a] : {std::pair{1, 1}, {3, 1}, {6, 2}, {11, 3}, {17, 6}, {64, 16}}) {
      cases.push_back({algo, critics, d, a});
    }
  }
  return cases;
}

INSTANTIATE_TEST_SUITE_P(EveryShape, Shapes, ::testing::ValuesIn(AllCases()),
                         [](const auto& info) { return CaseName(info.param); });

}  // namespace
}  // namespace desac::learner
