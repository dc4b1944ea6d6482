// The Eigen policy against LibTorch's model::Actor on the same weights.
#include "model/eigen_policy.h"

#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "gtest/gtest.h"
#include "model/networks.h"

namespace desac::model {
namespace {

NetworkOptions Sized(int observations, int actions, int hidden, int layers) {
  NetworkOptions o;
  o.observation_size = observations;
  o.action_size = actions;
  o.hidden = hidden;
  o.layers = layers;
  return o;
}

// The largest |reference - v| / max(1, |reference|): float sums in another
// order differ by a few ulps of the result.
float MaxDifference(const torch::Tensor& reference, const std::vector<float>& v) {
  const torch::Tensor c = reference.contiguous();
  float worst = 0;
  for (int64_t i = 0; i < c.numel(); ++i) {
    const float r = c.data_ptr<float>()[i];
    worst = std::max(worst, std::abs(r - v[i]) / std::max(1.0f, std::abs(r)));
  }
  return worst;
}

TEST(EigenPolicy, ForwardAndActionsMatchLibTorchWithin1e6Relative) {
  for (const NetworkOptions& o : {Sized(5, 1, 64, 2), Sized(5, 1, 16, 3), Sized(7, 2, 32, 1)}) {
    torch::manual_seed(11);
    internal::Actor actor(o);
    {
      // The head three times its initial scale and biased, so that mu passes 1
      // and log_std's clamp at 2 is exercised.
      torch::NoGradGuard no_grad;
      actor->head->weight.mul_(3.0);
      actor->head->bias.slice(0, 0, o.action_size).fill_(1.2);
      actor->head->bias.slice(0, o.action_size, 2 * o.action_size).fill_(2.5);
    }
    absl::StatusOr<EigenPolicy> policy = EigenPolicy::FromWeights(o, {5, internal::ToNamedTensors(*actor)});
    ASSERT_TRUE(policy.ok()) << policy.status();
    EXPECT_EQ(policy->version(), 5);
    for (int64_t n : {1, 16, 256, 1024}) {
      const torch::Tensor obs = torch::rand({n, o.observation_size}) * 6.0 - 3.0;
      const torch::Tensor noise = torch::randn({n, o.action_size});
      torch::NoGradGuard no_grad;
      const auto [mu, log_std] = actor->forward(obs);
      std::vector<float> e_mu(n * o.action_size), e_log_std(n * o.action_size), act(n * o.action_size),
          sampled(n * o.action_size);
      policy->Forward(obs.data_ptr<float>(), n, e_mu.data(), e_log_std.data());
      policy->ActDeterministic(obs.data_ptr<float>(), n, act.data());
      policy->ActWithNoise(obs.data_ptr<float>(), noise.data_ptr<float>(), n, sampled.data());
      EXPECT_LE(MaxDifference(mu, e_mu), 1e-6) << "n " << n << ", hidden " << o.hidden;
      EXPECT_LE(MaxDifference(log_std, e_log_std), 1e-6) << n;
      EXPECT_LE(MaxDifference(torch::tanh(mu), act), 1e-6) << n;
      EXPECT_LE(MaxDifference(torch::tanh(mu + torch::exp(log_std) * noise), sampled), 1e-6) << n;
      if (n == 1024) {
        EXPECT_GT(mu.abs().max().item<float>(), 1.0f);  // the test covers more than small values
        EXPECT_EQ(log_std.max().item<float>(), 2.0f);   // and the clamp
      }
    }
  }
}

TEST(EigenPolicy, WeightsOfAnotherNetworkAreRefusedNamingTheTensor) {
  const NetworkOptions o = Sized(5, 1, 64, 2);
  internal::Actor actor(o);
  const WeightsSnapshot good{1, internal::ToNamedTensors(*actor)};
  ASSERT_TRUE(EigenPolicy::FromWeights(o, good).ok());
  EXPECT_EQ(EigenPolicy::FromWeights(Sized(5, 1, 32, 2), good).status().message(),
            "policy weight trunk.0.weight has shape [64, 5], expected [32, 5]");
  EXPECT_EQ(EigenPolicy::FromWeights(Sized(5, 1, 64, 3), good).status().message(),
            "policy weights lack trunk.4.weight or trunk.4.bias");
  WeightsSnapshot extra = good;
  extra.tensors.push_back(extra.tensors.back());
  extra.tensors.back().name = "critic.weight";
  EXPECT_EQ(EigenPolicy::FromWeights(o, extra).status().message(), "policy weights hold 7 tensors, the actor has 6");
  WeightsSnapshot short_bias = good;
  for (NamedTensor& t : short_bias.tensors) {
    if (t.name == "head.bias") t.values.pop_back();
  }
  EXPECT_EQ(EigenPolicy::FromWeights(o, short_bias).status().message(),
            "policy weight head.bias holds 1 values, its shape needs 2");
  // An actor refuses a publication with a non-finite value, naming the tensor.
  WeightsSnapshot nan = good;
  for (NamedTensor& t : nan.tensors) {
    if (t.name == "trunk.2.bias") t.values[3] = std::nanf("");
  }
  EXPECT_EQ(EigenPolicy::FromWeights(o, nan).status().message(),
            "weights: tensor trunk.2.bias holds a non-finite value (nan at index 3)");
}

}  // namespace
}  // namespace desac::model
