// The fused IQN head (model/iqn_head.h) against the LibTorch graph it replaces:
// values and every gradient on random inputs, within 1e-5 of the largest
// reference entry, and its cosine features against double-precision cos.
#include "model/iqn_head.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>

#include "gtest/gtest.h"
#include "learner/losses.h"
#include "model/networks.h"

namespace desac::model {
namespace {

using torch::Tensor;

// max |a - b| / max |b|: the error relative to the reference's scale, so an
// entry near zero does not turn float rounding into a large ratio.
double RelativeError(const Tensor& a, const Tensor& b) {
  const double scale = b.abs().max().item<double>();
  return (a - b).abs().max().item<double>() / std::max(scale, 1e-30);
}

constexpr double kTolerance = 1e-5;

TEST(CosineFeatures, ChebyshevRecurrenceStaysWithinOneMillionthOfCos) {
  constexpr int kEmbedding = 64;
  float row[kEmbedding];
  double worst = 0.0;
  for (int t = 0; t <= 4000; ++t) {
    const float tau = static_cast<float>(t) / 4000.0f;  // 0 and 1 included: the recurrence's worst
    CosineFeatureRow(tau, kEmbedding, row);
    for (int j = 0; j < kEmbedding; ++j) {
      worst = std::max(worst, std::fabs(row[j] - std::cos(M_PI * j * static_cast<double>(tau))));
    }
  }
  // float rounding alone is up to 6e-8 near +-1; the recurrence adds little.
  EXPECT_LT(worst, 1e-6);
}

struct Sizes {
  int batch, quantiles, target_quantiles, embedding, hidden;
  double kappa;
};

// Every test runs each kernel version this CPU supports: the one it
// dispatches to and the narrower ones, which other machines run.
std::vector<KernelIsa> SupportedIsas() {
  std::vector<KernelIsa> isas;
  for (KernelIsa isa : {KernelIsa::kAvx512, KernelIsa::kAvx2, KernelIsa::kBaseline}) {
    if (KernelIsaSupported(isa)) isas.push_back(isa);
  }
  return isas;
}

class FusedHead : public ::testing::TestWithParam<std::tuple<Sizes, KernelIsa>> {
 protected:
  void SetUp() override {
    torch::manual_seed(17);
    const Sizes& s = GetSizes();
    NetworkOptions o;
    o.observation_size = 5;
    o.action_size = 1;
    o.algo = Algo::kDesac;
    o.embedding = s.embedding;
    o.hidden = s.hidden;
    critic_ = internal::QuantileCritic(o);
    // Random biases too (torch starts them small), so every ReLU sees both signs.
    torch::NoGradGuard no_grad;
    for (Tensor& p : critic_->parameters()) p.uniform_(-0.3, 0.3);
    obs_ = torch::rand({s.batch, 5}) * 2 - 1;
    act_ = torch::rand({s.batch, 1}) * 2 - 1;
    taus_ = torch::rand({s.batch, s.quantiles});
    y_ = torch::randn({s.batch, s.target_quantiles});
  }

  std::vector<Tensor> Gradients(const Tensor& objective, const Tensor& action_leaf) {
    std::vector<Tensor> inputs = critic_->parameters();
    inputs.push_back(action_leaf);
    return torch::autograd::grad({objective}, inputs);
  }

  const Sizes& GetSizes() const { return std::get<0>(GetParam()); }

  internal::QuantileCritic critic_{nullptr};
  IqnHead head_{std::get<1>(GetParam())};
  Tensor obs_, act_, taus_, y_;
};

TEST_P(FusedHead, ForwardEqualsTheGraph) {
  torch::NoGradGuard no_grad;
  const Tensor reference = critic_->forward(obs_, act_, internal::CosineFeatures(taus_, GetSizes().embedding));
  const Tensor fused = critic_->FusedForward(obs_, act_, taus_, head_);
  ASSERT_EQ(fused.sizes(), reference.sizes());
  EXPECT_LT(RelativeError(fused, reference), kTolerance);
}

TEST_P(FusedHead, QuantileLossAndEveryGradientEqualTheGraph) {
  const Sizes& s = GetSizes();
  const Tensor leaf_ref = act_.clone().requires_grad_(true), leaf = act_.clone().requires_grad_(true);
  const Tensor z = critic_->forward(obs_, leaf_ref, internal::CosineFeatures(taus_, s.embedding));
  const Tensor reference = learner::internal::QuantileLoss(z, taus_, y_, s.kappa);
  const Tensor fused = critic_->FusedQuantileLoss(obs_, leaf, taus_, y_, s.kappa, head_);
  EXPECT_NEAR(fused.item<double>(), reference.item<double>(), kTolerance * reference.item<double>());

  const std::vector<Tensor> g_ref = Gradients(reference, leaf_ref), g = Gradients(fused, leaf);
  const auto names = critic_->named_parameters().keys();
  for (size_t i = 0; i < g.size(); ++i) {
    const std::string what = i < names.size() ? names[i] : "action";
    EXPECT_LT(RelativeError(g[i], g_ref[i]), kTolerance) << what;
    EXPECT_GT(g_ref[i].abs().max().item<double>(), 0.0) << what << ": a gradient that cannot tell";
  }
}

TEST_P(FusedHead, MeanQAndItsActionGradientEqualTheGraph) {
  const Sizes& s = GetSizes();
  const Tensor leaf_ref = act_.clone().requires_grad_(true), leaf = act_.clone().requires_grad_(true);
  // Different weights per sample, so a row mix-up in the backward would show.
  const Tensor weights = torch::rand({s.batch});
  const Tensor q_ref = critic_->forward(obs_, leaf_ref, internal::CosineFeatures(taus_, s.embedding)).mean(1);
  const Tensor q = critic_->FusedMeanQ(obs_, leaf, taus_, head_);
  EXPECT_LT(RelativeError(q.detach(), q_ref.detach()), kTolerance);
  const Tensor dq_ref = torch::autograd::grad({(q_ref * weights).sum()}, {leaf_ref})[0];
  const Tensor dq = torch::autograd::grad({(q * weights).sum()}, {leaf})[0];
  EXPECT_LT(RelativeError(dq, dq_ref), kTolerance);
}

TEST_P(FusedHead, GivesTheSameBitsOnEveryCall) {
  torch::NoGradGuard no_grad;
  const Tensor first = critic_->FusedForward(obs_, act_, taus_, head_);
  IqnHead other(std::get<1>(GetParam()));  // fresh scratch
  EXPECT_TRUE(torch::equal(critic_->FusedForward(obs_, act_, taus_, other), first));
}

// Default sizes (ALGORITHM.md), the fast preset's K = 16 with the Huber loss,
// and odd sizes: K not a multiple of the 8-row feature groups, K' not of the
// 16-lane loss, H = 32, E = 8, a batch that leaves a partial block.
INSTANTIATE_TEST_SUITE_P(
    Sizes, FusedHead,
    ::testing::Combine(::testing::Values(Sizes{256, 32, 32, 64, 64, 0.0}, Sizes{64, 16, 16, 64, 64, 1.0},
                                         Sizes{37, 7, 5, 8, 32, 0.0}, Sizes{9, 3, 48, 64, 48, 0.5}),
                       ::testing::ValuesIn(SupportedIsas())),
    [](const auto& info) {
      const Sizes& s = std::get<0>(info.param);
      return "B" + std::to_string(s.batch) + "K" + std::to_string(s.quantiles) + "Kt" +
             std::to_string(s.target_quantiles) + "E" + std::to_string(s.embedding) + "H" + std::to_string(s.hidden) +
             "_" + KernelIsaName(std::get<1>(info.param));
    });

TEST(FusedHeadSupport, NeedsAHiddenWidthOfWholeVectors) {
  EXPECT_TRUE(IqnHeadSupports(64, 64));
  EXPECT_TRUE(IqnHeadSupports(1, 16));
  EXPECT_FALSE(IqnHeadSupports(64, 24));
  EXPECT_FALSE(IqnHeadSupports(0, 64));
  EXPECT_TRUE(KernelIsaSupported(BestKernelIsa()));
  EXPECT_TRUE(KernelIsaSupported(KernelIsa::kBaseline));
  EXPECT_STREQ(KernelIsaName(KernelIsa::kAvx2), "avx2");
}

}  // namespace
}  // namespace desac::model
