// The update's math against hand-computed values (ALGORITHM.md).
#include <torch/script.h>
#include <torch/torch.h>

#include <cmath>

#include "fmt/format.h"
#include "gtest/gtest.h"
#include "learner/critic_ensemble.h"
#include "learner/learner.h"
#include "learner/losses.h"
#include "model/agent.h"
#include "model/checkpoint_format.h"
#include "model/networks.h"
#include "tests/support/random_transitions.h"
#include "tests/support/sized_options.h"

namespace desac::learner::internal {
namespace {

using testing::RadarSized;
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
    const Tensor l =
        kappa == 0.0 ? d.abs() : torch::where(d.abs() <= kappa, 0.5 * d * d / kappa, d.abs() - 0.5 * kappa);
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
  // The ensemble above (u_e = 1, u_a = 2/3), r = 1, log pi' = -1, alpha = 0.5,
  // gamma = 0.9, w_e = 0.1, w_a = -0.3: r + w_e u_e + w_a u_a = 1 + 0.1 - 0.2 = 0.9.
  const Tensor zt = torch::tensor({1.0f, 2.0f, 3.0f, 3.0f, 4.0f, 5.0f}).reshape({2, 1, 3});
  const Tensor r = torch::ones({1, 1}), log_pi = -torch::ones({1, 1});
  const Tensor ue = torch::ones({1, 1}), ua = torch::full({1, 1}, 2.0f / 3.0f);
  const Tensor terminal = DistributionalTarget(r, torch::zeros({1, 1}), zt, log_pi, 0.5, 0.9, ue, ua, 0.1, -0.3);
  EXPECT_TRUE(torch::allclose(terminal, torch::full({1, 3}, 0.9f)));
  // Timeout: bootstraps from mean_i Zt = [2, 3, 4] plus the entropy bonus 0.5.
  const Tensor timeout = DistributionalTarget(r, torch::ones({1, 1}), zt, log_pi, 0.5, 0.9, ue, ua, 0.1, -0.3);
  EXPECT_TRUE(torch::allclose(
      timeout, torch::tensor({0.9f + 0.9f * 2.5f, 0.9f + 0.9f * 3.5f, 0.9f + 0.9f * 4.5f}).unsqueeze(0)));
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
  EXPECT_TRUE(std::isinf((-torch::log(1 - torch::tanh(far).pow(2))).item<float>()));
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
  o.observation_size = 5;
  o.action_size = 1;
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
  LearnerOptions o = RadarSized();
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

// Update-level tests: a Learner update against the plain formulas of
// ALGORITHM.md, recomputed here from the networks in its checkpoints and the
// random draws the update reports in an UpdateProbe.

// The networks of a learner checkpoint, as the reference LibTorch modules.
struct Networks {
  model::internal::Actor actor{nullptr};
  std::vector<model::internal::QuantileCritic> quantile;
  std::vector<model::internal::SacCritic> sac;
};

Networks LoadNetworks(const std::string& path, const LearnerOptions& o, bool target) {
  torch::serialize::InputArchive archive;
  archive.load_from(path);
  auto read = [&](const std::string& key, torch::nn::Module& m) {
    torch::serialize::InputArchive sub;
    archive.read(key, sub);
    m.load(sub);
  };
  Networks n;
  n.actor = model::internal::Actor(o.network);
  read(model::checkpoint::kActor, *n.actor);
  for (int i = 0; i < o.network.critics; ++i) {
    const std::string key = target ? model::checkpoint::TargetKey(i) : model::checkpoint::CriticKey(i);
    if (o.network.algo == model::Algo::kDesac) {
      n.quantile.emplace_back(o.network);
      read(key, *n.quantile.back());
    } else {
      n.sac.emplace_back(o.network);
      read(key, *n.sac.back());
    }
  }
  return n;
}

Tensor FromVector(const std::vector<float>& v, std::vector<int64_t> shape) { return torch::tensor(v).reshape(shape); }

Tensor Obs(const std::vector<float>& v) { return FromVector(v, {-1, testing::TestSpec().observation_size}); }

LearnerOptions UpdateTestOptions(model::Algo algo, int critics) {
  LearnerOptions o = RadarSized();
  o.network.algo = algo;
  o.network.critics = critics;
  o.batch_size = 32;
  o.quantiles = 8;
  o.target_quantiles = 6;  // K != K', so a mix-up of the two shows
  o.actor_lr = o.critic_lr = o.alpha_lr = 1e-3;
  o.epistemic_weight = 0.5;  // large, so the intrinsic terms matter in y
  o.aleatoric_weight = -0.25;
  o.seed = 21;
  return o;
}

// A batch with a terminal transition (row 0) and a non-terminal one (row 1),
// which a timeout is: it bootstraps.
replay::Transitions BatchWithTerminalAndTimeout(uint64_t seed) {
  replay::Transitions b = desac::testing::RandomTransitions(32, seed);
  b.terminated[0] = 1;
  b.terminated[1] = 0;
  return b;
}

// The largest |a - b| over the largest |b|: a relative error for vectors.
double RelativeError(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0, scale = 1e-30;
  for (size_t k = 0; k < std::min(a.size(), b.size()); ++k) {
    worst = std::max(worst, std::fabs(double(a[k]) - b[k]));
    scale = std::max(scale, std::fabs(double(b[k])));
  }
  return worst / scale;
}

// One update with its draws recorded, and the learner's checkpoints just
// before (actor and targets as the update found them) and just after (the
// online critics that step 6 used).
struct ProbedUpdate {
  UpdateProbe probe;
  UpdateReport report;
  std::string before, after;
};

ProbedUpdate RunProbedUpdate(Learner& l, const replay::Transitions& batch, const std::string& name) {
  ProbedUpdate u{{}, {}, ::testing::TempDir() + name + "_before.pt", ::testing::TempDir() + name + "_after.pt"};
  EXPECT_TRUE(l.Save(u.before, "{}").ok());
  u.report = *l.Update(batch, UpdateScope::kFull, &u.probe);
  EXPECT_TRUE(l.Save(u.after, "{}").ok());
  return u;
}

// a^ = tanh(u) and log pi^ for the recorded noise, differentiable in the actor's weights.
struct ActorSample {
  Tensor action, log_pi;  // [B, 1] each
};

ActorSample Resample(model::internal::Actor& actor, const Tensor& obs, const std::vector<float>& noise) {
  auto [mu, log_std] = actor->forward(obs);
  const Tensor u = mu + torch::exp(log_std) * FromVector(noise, {obs.size(0), 1});
  return {torch::tanh(u), model::internal::TanhGaussianLogProb(u, mu, log_std)};
}

// d loss / d(actor parameters), flattened in the learner's order.
std::vector<float> ActorGradient(const Tensor& loss, model::internal::Actor& actor) {
  std::vector<float> flat;
  for (const Tensor& g : torch::autograd::grad({loss}, actor->parameters())) {
    const std::vector<float> v = ToVector(g);
    flat.insert(flat.end(), v.begin(), v.end());
  }
  return flat;
}

// Step 4 by hand, in double, from the checkpoint before the update and the
// update's own draws (a', log pi', tau'): the bootstrap from the target critics
// at (s', a'); u_e, u_a from the same Zt (kNext) or from the online critics at
// (s, a) and the same taus (kCurrent), dropped on terminal rows when masked.
void ExpectDesacTargetIsTheFormula(IntrinsicAt at, bool mask_terminal) {
  SCOPED_TRACE(fmt::format("intrinsic at {}, masked {}", IntrinsicAtName(at), mask_terminal));
  LearnerOptions o = UpdateTestOptions(model::Algo::kDesac, 3);
  o.intrinsic_at = at;
  o.mask_intrinsic_on_terminal = mask_terminal;
  o.epistemic_weight = 0.5;  // large enough that a wrong u_e moves y beyond the tolerance
  o.aleatoric_weight = -0.25;
  std::unique_ptr<Learner> l = *Learner::Create(o);
  ASSERT_TRUE(l->Update(desac::testing::RandomTransitions(32, 1)).ok());  // targets != online, alpha moved
  const replay::Transitions batch = BatchWithTerminalAndTimeout(2);
  const ProbedUpdate u = RunProbedUpdate(*l, batch, "update_target");
  const UpdateProbe& probe = u.probe;
  const UpdateReport& report = u.report;

  const int n = 3, bsz = 32, kt = 6;
  Networks targets = LoadNetworks(u.before, o, /*target=*/true);
  Networks online = LoadNetworks(u.before, o, /*target=*/false);
  const Tensor next_obs = Obs(batch.next_observations), next_act = FromVector(probe.next_actions, {bsz, 1});
  const Tensor features =
      model::internal::CosineFeatures(FromVector(probe.target_taus, {bsz, kt}), o.network.embedding);
  const Tensor obs = Obs(batch.observations), act = FromVector(batch.actions, {bsz, 1});
  std::vector<Tensor> zt, zc;
  for (int i = 0; i < n; ++i) {
    zt.push_back(targets.quantile[i]->forward(next_obs, next_act, features));
    zc.push_back(online.quantile[i]->forward(obs, act, features));
  }
  const Tensor z = torch::stack(zt).to(torch::kFloat64);  // [N, B, K']
  const Tensor zu = at == IntrinsicAt::kCurrent ? torch::stack(zc).to(torch::kFloat64) : z;
  auto zv = z.accessor<double, 3>();
  auto uv = zu.accessor<double, 3>();
  double ue_sum = 0, ua_sum = 0;
  for (int b = 0; b < bsz; ++b) {
    double ue = 0, ua = 0, mean_over_critics[6];
    for (int k = 0; k < kt; ++k) {
      double m = 0, u_mean = 0, u_var = 0;
      for (int i = 0; i < n; ++i) m += zv[i][b][k] / n;
      for (int i = 0; i < n; ++i) u_mean += uv[i][b][k] / n;
      for (int i = 0; i < n; ++i) u_var += (uv[i][b][k] - u_mean) * (uv[i][b][k] - u_mean) / n;
      ue += u_var / kt;  // mean over k of the variance across critics
      mean_over_critics[k] = m;
    }
    for (int i = 0; i < n; ++i) {
      double m = 0, m2 = 0;
      for (int k = 0; k < kt; ++k) m += uv[i][b][k] / kt;
      for (int k = 0; k < kt; ++k) m2 += (uv[i][b][k] - m) * (uv[i][b][k] - m) / kt;
      ua += m2 / n;  // mean over critics of the variance across k
    }
    ue_sum += ue;
    ua_sum += ua;
    const double not_done = 1.0 - batch.terminated[b];
    const double intrinsic = (mask_terminal ? not_done : 1.0) * (o.epistemic_weight * ue + o.aleatoric_weight * ua);
    for (int k = 0; k < kt; ++k) {
      const double y = batch.rewards[b] + intrinsic +
                       o.gamma * not_done * (mean_over_critics[k] - probe.alpha * probe.next_log_pi[b]);
      EXPECT_NEAR(probe.target[b * kt + k], y, 1e-5 * std::max(1.0, std::fabs(y))) << "row " << b << ", k " << k;
    }
  }
  // The terminal row has neither the bootstrap nor the entropy term: y is the
  // same for every k; the timeout row varies with k.
  for (int k = 1; k < kt; ++k) EXPECT_EQ(probe.target[k], probe.target[0]);
  EXPECT_NE(probe.target[kt + 1], probe.target[kt]);
  if (mask_terminal) {
    EXPECT_NEAR(probe.target[0], batch.rewards[0], 1e-6);  // r alone
  }
  // Measured off by 3e-9 to 5e-8 relative; a 3.7e-4 once was another test's checkpoint (shared temp files, fixed).
  EXPECT_NEAR(report.epistemic_mean, ue_sum / bsz, 1e-5 * ue_sum / bsz);
  EXPECT_NEAR(report.aleatoric_mean, ua_sum / bsz, 1e-5 * ua_sum / bsz);
}

TEST(Update, DesacTargetIsTheFormulaOnTheTargetCritics) { ExpectDesacTargetIsTheFormula(IntrinsicAt::kNext, false); }

TEST(Update, DesacIntrinsicTermsAtTheCurrentPairComeFromTheOnlineCritics) {
  ExpectDesacTargetIsTheFormula(IntrinsicAt::kCurrent, false);
  ExpectDesacTargetIsTheFormula(IntrinsicAt::kCurrent, true);
}

TEST(Update, DesacMaskedIntrinsicTermsAreZeroOnTerminalTransitions) {
  ExpectDesacTargetIsTheFormula(IntrinsicAt::kNext, true);
}

// Step 6: the actor's gradient, as the update splits it (entropy term by
// autograd, the critics' part through dQ/da at a^), equals autograd of the
// plain L_actor = mean_b(alpha log pi^ - (1/N) sum_i mean_k Z_i(s, a^, beta tau^))
// on the online critics after their step; the taus are beta * U(0, 1).
TEST(Update, DesacActorGradientIsAutogradOfTheCvarObjective) {
  LearnerOptions o = UpdateTestOptions(model::Algo::kDesac, 3);
  o.beta = 0.7;
  std::unique_ptr<Learner> l = *Learner::Create(o);
  ASSERT_TRUE(l->Update(desac::testing::RandomTransitions(32, 1)).ok());
  const replay::Transitions batch = BatchWithTerminalAndTimeout(3);
  const ProbedUpdate u = RunProbedUpdate(*l, batch, "update_actor");
  const UpdateProbe& probe = u.probe;
  const UpdateReport& report = u.report;

  // beta tau^ with tau^ ~ U(0, 1): inside [0, beta], mean beta / 2 (256 draws, 5 sigma).
  const Tensor taus = FromVector(probe.actor_taus, {32, 8});
  EXPECT_LE(taus.max().item<double>(), o.beta);
  EXPECT_GE(taus.min().item<double>(), 0.0);
  EXPECT_NEAR(taus.mean().item<double>(), o.beta / 2, 5 * o.beta / std::sqrt(12.0 * 256));

  model::internal::Actor actor = LoadNetworks(u.before, o, false).actor;
  Networks critics = LoadNetworks(u.after, o, false);  // online critics after step 5
  const Tensor obs = Obs(batch.observations);
  const ActorSample a = Resample(actor, obs, probe.actor_noise);
  const Tensor log_pi = a.log_pi;
  const Tensor features = model::internal::CosineFeatures(taus, o.network.embedding);
  Tensor q = torch::zeros({32});
  for (int i = 0; i < 3; ++i) q = q + critics.quantile[i]->forward(obs, a.action, features).mean(1) / 3;
  const Tensor loss = (probe.alpha * log_pi.squeeze(1) - q).mean();
  EXPECT_LE(RelativeError(probe.actor_gradient, ActorGradient(loss, actor)), 1e-5);
  EXPECT_NEAR(report.actor_loss, loss.item<double>(), 1e-5 * std::fabs(loss.item<double>()));
  EXPECT_NEAR(report.q_mean, q.mean().item<double>(), 1e-5 * std::fabs(q.mean().item<double>()));
  EXPECT_NEAR(report.log_pi_mean, log_pi.mean().item<double>(), 1e-5);
}

// SAC's actor follows, per sample, the lowest of its critics: autograd of
// mean_b(alpha log pi^ - min_i Q_i(s, a^)); with one critic (the paper's SAC)
// the target is that critic's, no minimum.
TEST(Update, SacActorFollowsEachSamplesLowestCriticAndTargetsTakeTheMin) {
  for (int n : {1, 3}) {
    const LearnerOptions o = UpdateTestOptions(model::Algo::kSac, n);
    std::unique_ptr<Learner> l = *Learner::Create(o);
    ASSERT_TRUE(l->Update(desac::testing::RandomTransitions(32, 1)).ok());
    const replay::Transitions batch = BatchWithTerminalAndTimeout(4);
    const ProbedUpdate u = RunProbedUpdate(*l, batch, "update_sac");
    const UpdateProbe& probe = u.probe;

    // Target: r + gamma (1 - terminated) (min_i Qt_i(s', a') - alpha log pi').
    Networks targets = LoadNetworks(u.before, o, /*target=*/true);
    const Tensor next_obs = Obs(batch.next_observations), next_act = FromVector(probe.next_actions, {32, 1});
    std::vector<std::vector<float>> qt;
    for (int i = 0; i < n; ++i) qt.push_back(ToVector(targets.sac[i]->forward(next_obs, next_act)));
    ASSERT_EQ(probe.target.size(), 32u);
    for (int b = 0; b < 32; ++b) {
      double lowest = qt[0][b];
      for (int i = 1; i < n; ++i) lowest = std::min<double>(lowest, qt[i][b]);
      const double y =
          batch.rewards[b] + o.gamma * (1.0 - batch.terminated[b]) * (lowest - probe.alpha * probe.next_log_pi[b]);
      EXPECT_NEAR(probe.target[b], y, 1e-5 * std::max(1.0, std::fabs(y))) << "N = " << n << ", row " << b;
    }

    model::internal::Actor actor = LoadNetworks(u.before, o, false).actor;
    Networks critics = LoadNetworks(u.after, o, false);
    const Tensor obs = Obs(batch.observations);
    const ActorSample a = Resample(actor, obs, probe.actor_noise);
    std::vector<Tensor> q;
    for (int i = 0; i < n; ++i) q.push_back(critics.sac[i]->forward(obs, a.action).squeeze(1));
    const Tensor lowest = std::get<0>(torch::stack(q).min(0));
    if (n == 3) {  // the case needs samples whose lowest critic is not critic 0
      const Tensor which = std::get<1>(torch::stack(q).min(0));
      EXPECT_GT((which != 0).sum().item<int64_t>(), 0);
    }
    const Tensor loss = (probe.alpha * a.log_pi.squeeze(1) - lowest).mean();
    EXPECT_LE(RelativeError(probe.actor_gradient, ActorGradient(loss, actor)), 1e-5) << "N = " << n;
  }
}

// Step 7 after one update from alpha_0 = 0.1: Adam's first step (bias-corrected
// m = g, sqrt(v) = |g|) moves log alpha by -lr g / (|g| + eps), about lr against
// the sign of g = dL_alpha / dlog_alpha = -(mean log pi^ + target_entropy).
TEST(Update, AlphaTakesAdamsFirstStepAgainstTheEntropyGap) {
  for (model::Algo algo : {model::Algo::kDesac, model::Algo::kSac}) {
    const LearnerOptions o = UpdateTestOptions(algo, 2);
    std::unique_ptr<Learner> l = *Learner::Create(o);
    const UpdateReport r = *l->Update(desac::testing::RandomTransitions(32, 5));
    const double g = -(r.log_pi_mean + o.target_entropy);
    ASSERT_GT(std::fabs(g), 1e-3);
    const double expected = o.initial_alpha * std::exp(-o.alpha_lr * g / (std::fabs(g) + o.adam_eps));
    EXPECT_NEAR(r.alpha, expected, 1e-7) << model::AlgoName(algo);
    EXPECT_NEAR(l->alpha(), expected, 1e-7);
  }
}

}  // namespace
}  // namespace desac::learner::internal
