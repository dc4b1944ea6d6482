// The update's math against hand-computed values (ALGORITHM.md).
#include <torch/script.h>
#include <torch/torch.h>

#include <cmath>

#include "gtest/gtest.h"
#include "learner/learner.h"
#include "learner/losses.h"
#include "model/agent.h"
#include "model/networks.h"

namespace desac::learner::internal {
namespace {

using torch::Tensor;

Tensor Row(std::initializer_list<float> v) { return torch::tensor(std::vector<float>(v)).unsqueeze(0); }

// z = [0, 1, 2] at taus [0.1, 0.5, 0.9] against y = [0.5, 1.5, 3]. Pinball,
// j by j (mean over k of |tau_j - 1{d < 0}| |d|):
//   j=0: d = .5, 1.5, 3, all >= 0: .1 * 5 / 3 = 1/6
//   j=1: d = -.5, .5, 2: .5 * 3 / 3 = 1/2
//   j=2: d = -1.5, -.5, 1: (.1 * 1.5 + .1 * .5 + .9 * 1) / 3 = 1.1 / 3
// loss = 1/6 + 1/2 + 1.1/3 = 1.0333...
TEST(QuantileLoss, PinballOnAThreeByThreeCase) {
  const Tensor loss = QuantileLoss(Row({0, 1, 2}), Row({0.1f, 0.5f, 0.9f}), Row({0.5f, 1.5f, 3}), 0.0);
  EXPECT_NEAR(loss.item<double>(), 1.0 / 6 + 0.5 + 1.1 / 3, 1e-6);
}

// Huber / kappa with kappa = 1: L(d) = d^2 / 2 for |d| <= 1, |d| - 1/2 beyond.
//   j=0: .1 * (.125 + 1 + 2.5) / 3 = .120833
//   j=1: .5 * (.125 + .125 + 1.5) / 3 = .291667
//   j=2: (.1 * 1 + .1 * .125 + .9 * .5) / 3 = .1875
TEST(QuantileLoss, HuberOnAThreeByThreeCase) {
  const Tensor loss = QuantileLoss(Row({0, 1, 2}), Row({0.1f, 0.5f, 0.9f}), Row({0.5f, 1.5f, 3}), 1.0);
  EXPECT_NEAR(loss.item<double>(), 0.6, 1e-6);
}

TEST(QuantileLoss, GradientMatchesAutogradOfTheTensorFormula) {
  torch::manual_seed(3);
  for (double kappa : {0.0, 0.7}) {
    const Tensor z0 = torch::randn({4, 5}), taus = torch::rand({4, 5}), y = torch::randn({4, 6});
    Tensor z = z0.clone().requires_grad_(true);
    QuantileLoss(z, taus, y, kappa).backward();
    // Reference: the same loss as plain tensor operations.
    Tensor zr = z0.clone().requires_grad_(true);
    const Tensor d = y.unsqueeze(1) - zr.unsqueeze(2);
    const Tensor w = (taus.unsqueeze(2) - (d.detach() < 0).to(torch::kFloat)).abs();
    const Tensor l = kappa == 0.0 ? d.abs()
                                  : torch::where(d.abs() <= kappa, 0.5 * d * d / kappa, d.abs() - 0.5 * kappa);
    const Tensor reference = (w * l).mean(2).sum(1).mean(0);
    reference.backward();
    EXPECT_NEAR(QuantileLoss(z0, taus, y, kappa).item<double>(), reference.item<double>(), 1e-5);
    EXPECT_TRUE(torch::allclose(z.grad(), zr.grad(), 1e-5, 1e-6)) << kappa;
  }
}

// Two critics, one state, three target quantiles: [1, 2, 3] and [3, 4, 5].
// Across critics each quantile differs by 2: population variance 1, so u_e = 1.
// Within a critic the variance of {1, 2, 3} is 2/3, so u_a = 2/3.
TEST(Uncertainty, ConstructedEnsemble) {
  const Tensor zt = torch::tensor({1.0f, 2.0f, 3.0f, 3.0f, 4.0f, 5.0f}).reshape({2, 1, 3});
  EXPECT_NEAR(model::internal::EpistemicUncertainty(zt).item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(model::internal::AleatoricUncertainty(zt).item<double>(), 2.0 / 3.0, 1e-6);
  // Identical critics have no epistemic uncertainty.
  const Tensor same = torch::tensor({1.0f, 2.0f, 3.0f, 1.0f, 2.0f, 3.0f}).reshape({2, 1, 3});
  EXPECT_EQ(model::internal::EpistemicUncertainty(same).item<double>(), 0.0);
}

TEST(Targets, TerminalDoesNotBootstrapAndTimeoutDoes) {
  // Same ensemble as above, r = 1, log pi' = -1, alpha = 0.5, gamma = 0.9,
  // w_e = 0.1, w_a = -0.3: r + w_e u_e + w_a u_a = 1 + 0.1 - 0.2 = 0.9.
  const Tensor zt = torch::tensor({1.0f, 2.0f, 3.0f, 3.0f, 4.0f, 5.0f}).reshape({2, 1, 3});
  const Tensor r = torch::ones({1, 1}), log_pi = -torch::ones({1, 1});
  const Tensor terminal = DistributionalTarget(r, torch::zeros({1, 1}), zt, log_pi, 0.5, 0.9, 0.1, -0.3);
  EXPECT_TRUE(torch::allclose(terminal, torch::full({1, 3}, 0.9f)));
  // Timeout: bootstraps from mean_i Zt = [2, 3, 4] plus the entropy bonus 0.5.
  const Tensor timeout = DistributionalTarget(r, torch::ones({1, 1}), zt, log_pi, 0.5, 0.9, 0.1, -0.3);
  EXPECT_TRUE(torch::allclose(timeout, torch::tensor({0.9f + 0.9f * 2.5f, 0.9f + 0.9f * 3.5f,
                                                     0.9f + 0.9f * 4.5f}).unsqueeze(0)));
  // SAC: the minimum of the critics, 2 < 5.
  const Tensor qt = torch::tensor({5.0f, 2.0f}).reshape({2, 1, 1});
  EXPECT_NEAR(SacTarget(r, torch::ones({1, 1}), qt, log_pi, 0.5, 0.9).item<double>(), 1 + 0.9 * 2.5, 1e-6);
  EXPECT_NEAR(SacTarget(r, torch::zeros({1, 1}), qt, log_pi, 0.5, 0.9).item<double>(), 1.0, 1e-6);
}

TEST(Cvar, DistortedTausAverageTheLowestBetaOfTheDistribution) {
  // For returns uniform on [0, 1] (quantile function tau), CVaR_beta = beta / 2.
  at::Generator g = at::detail::createCPUGenerator(5);
  for (double beta : {1.0, 0.7, 0.4}) {
    const Tensor taus = CvarTaus(1000, 64, beta, g);
    EXPECT_LE(taus.max().item<double>(), beta);
    EXPECT_GE(taus.min().item<double>(), 0.0);
    // Mean of 64000 U(0, beta): standard error beta / sqrt(12 * 64000); 5 sigma.
    EXPECT_NEAR(taus.mean().item<double>(), beta / 2, 5 * beta / std::sqrt(12.0 * 64000));
  }
}

TEST(TanhGaussian, StableLogProbEqualsTheNaiveFormulaWhereBothAreFinite) {
  const Tensor u = torch::linspace(-5, 5, 101).unsqueeze(1);
  const Tensor mu = 0.3 * torch::ones_like(u), log_std = -0.5 * torch::ones_like(u);
  const Tensor stable = model::internal::TanhGaussianLogProb(u, mu, log_std);
  const double pi = 3.14159265358979323846;
  const Tensor std = torch::exp(log_std);
  const Tensor gaussian = -0.5 * ((u - mu) / std).pow(2) - log_std - 0.5 * std::log(2 * pi);
  const Tensor naive = gaussian - torch::log(1 - torch::tanh(u).pow(2));
  EXPECT_TRUE(torch::allclose(stable, naive, 1e-3, 1e-4));
  // Far out the naive form divides by 1 - tanh^2 = 0; the stable one stays finite.
  const Tensor far = torch::full({1, 1}, 20.0f);
  EXPECT_TRUE(std::isinf(
      (-torch::log(1 - torch::tanh(far).pow(2))).item<float>()));
  EXPECT_TRUE(std::isfinite(model::internal::TanhGaussianLogProb(far, far, torch::zeros({1, 1})).item<float>()));
}

TEST(Alpha, GradientRaisesAlphaWhenEntropyIsBelowTarget) {
  // log pi = 0.5 means entropy -0.5 < target -(-1) = ... i.e. log pi + target_entropy
  // = 0.5 - 1 = -0.5 < 0: entropy above target, alpha should fall.
  Tensor log_alpha = torch::zeros({1}, torch::requires_grad());
  AlphaLoss(log_alpha, torch::full({4, 1}, 0.5f), -1.0).backward();
  EXPECT_GT(log_alpha.grad().item<double>(), 0.0);  // descent lowers log alpha
  log_alpha.mutable_grad().zero_();
  // log pi = 2: entropy -2, below the target -1: alpha should rise.
  AlphaLoss(log_alpha, torch::full({4, 1}, 2.0f), -1.0).backward();
  EXPECT_LT(log_alpha.grad().item<double>(), 0.0);
  EXPECT_NEAR(log_alpha.grad().item<double>(), -(2.0 - 1.0), 1e-6);
}

TEST(SoftUpdate, MovesTauOfTheWay) {
  model::NetworkOptions o;
  model::internal::SacCritic online(o), target(o);
  {
    torch::NoGradGuard g;
    for (Tensor& p : online->parameters()) p.fill_(4.0);
    for (Tensor& p : target->parameters()) p.fill_(0.0);
  }
  model::internal::SoftUpdate(*online, *target, 0.25);
  for (const Tensor& p : target->parameters()) EXPECT_TRUE(torch::allclose(p, torch::full_like(p, 1.0)));
  model::internal::CopyParameters(*online, *target);
  for (const Tensor& p : target->parameters()) EXPECT_TRUE(torch::equal(p, torch::full_like(p, 4.0)));
}

TEST(CosineFeatures, AreCosinesOfPiJTau) {
  const Tensor f = model::internal::CosineFeatures(torch::tensor({0.25f}).reshape({1, 1}), 4);
  const double pi = 3.14159265358979323846;
  for (int j = 0; j < 4; ++j) EXPECT_NEAR(f[0][0][j].item<double>(), std::cos(pi * j * 0.25), 1e-6);
}

TEST(Export, TorchScriptPolicyLoadsBackAndActsLikeTheAgent) {
  LearnerOptions o;
  o.batch_size = 16;
  o.quantiles = o.target_quantiles = 4;
  std::unique_ptr<Learner> learner = *Learner::Create(o);
  const std::string checkpoint = ::testing::TempDir() + "export_test.pt";
  ASSERT_TRUE(learner->Save(checkpoint, "{}").ok());
  std::unique_ptr<model::Agent> agent = *model::Agent::Load(checkpoint, 1);
  const std::string exported = ::testing::TempDir() + "export_test_policy.pt";
  ASSERT_TRUE(agent->ExportTorchScript(exported).ok());
  torch::jit::Module module = torch::jit::load(exported);
  const Tensor obs = torch::rand({7, 5}) * 2 - 1;
  const Tensor scripted = module.forward({obs}).toTensor();
  ASSERT_EQ(scripted.sizes(), (std::vector<int64_t>{7, 1}));
  std::vector<float> actions(7);
  agent->Act(obs.contiguous().data_ptr<float>(), 7, /*deterministic=*/true, actions.data());
  for (int i = 0; i < 7; ++i) EXPECT_FLOAT_EQ(scripted[i][0].item<float>(), actions[i]);
  EXPECT_EQ(agent->ExportTorchScript("/no/such/dir/policy.pt").code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace desac::learner::internal
