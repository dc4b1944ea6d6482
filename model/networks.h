// The networks of ALGORITHM.md in LibTorch: the tanh-Gaussian actor, the IQN
// quantile critic and the SAC critic, plus the math shared by training and
// inference. Internal: included only by the few translation units that use
// torch (model/*.cc, learner/learner.cc, tests), never by public headers.
#pragma once

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/linear.h>
#include <torch/serialize/archive.h>

#include <string>
#include <vector>

#include "model/iqn_head.h"
#include "model/model_options.h"
#include "model/weights.h"

namespace desac::model::internal {

// in -> H (ReLU) -> ... (`layers` hidden layers) and, when out > 0, -> out.
torch::nn::Sequential MakeMlp(int in, int hidden, int layers, int out);

// s -> H -> H -> (mu, log_std); log_std clamped to [-20, 2].
struct ActorImpl : torch::nn::Module {
  explicit ActorImpl(const NetworkOptions& options);
  // mu and clamped log_std, [B, action_size] each.
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& observations);

  int action_size = 0;
  torch::nn::Sequential trunk{nullptr};
  torch::nn::Linear head{nullptr};
};
TORCH_MODULE(Actor);

// log pi(tanh(u) | s) for u = mu + std * eps: the Gaussian log density minus
// log(1 - tanh(u)^2), the latter computed stably as 2 (log 2 - u - softplus(-2u)).
torch::Tensor TanhGaussianLogProb(const torch::Tensor& u, const torch::Tensor& mu, const torch::Tensor& log_std);

struct PolicySample {
  torch::Tensor action;    // tanh(u), [B, A]
  torch::Tensor log_prob;  // summed over the A components, [B, 1]
  torch::Tensor noise;     // eps of u = mu + std * eps, [B, A]
};
// A reparameterised sample (gradients flow to the actor) with noise from `generator`.
PolicySample SamplePolicy(Actor& actor, const torch::Tensor& observations, at::Generator& generator);

// cos(pi * j * tau) for j = 0..E-1: [B, K] -> [B, K, E], computed in double
// and rounded once, like the fused head's features.
torch::Tensor CosineFeatures(const torch::Tensor& taus, int embedding);

// IQN critic: Z = Linear(ReLU(Linear(phi(s, a) * ReLU(W cos + b)))).
//
// forward() is the LibTorch graph, the reference; the Fused* methods run the
// head (everything after phi) on model/iqn_head.h's kernels with `head` as
// scratch, and agree with forward() and its gradients within float rounding.
struct QuantileCriticImpl : torch::nn::Module {
  explicit QuantileCriticImpl(const NetworkOptions& options);
  // observations [B, D], actions [B, A] (the spec's sizes), cosine features [B, K, E] -> [B, K].
  torch::Tensor forward(const torch::Tensor& observations, const torch::Tensor& actions,
                        const torch::Tensor& cosine_features);

  // Z at taus [B, K] -> [B, K], without gradients.
  torch::Tensor FusedForward(const torch::Tensor& observations, const torch::Tensor& actions, const torch::Tensor& taus,
                             IqnHead& head);
  // The quantile loss of ALGORITHM.md step 5 against y [B, K'] as a scalar
  // whose backward reaches every weight (and the inputs).
  torch::Tensor FusedQuantileLoss(const torch::Tensor& observations, const torch::Tensor& actions,
                                  const torch::Tensor& taus, const torch::Tensor& y, double kappa, IqnHead& head);
  // mean_k Z at taus [B, K] -> [B], whose backward reaches phi and the inputs
  // (the actions), never the head's weights: the actor's step.
  torch::Tensor FusedMeanQ(const torch::Tensor& observations, const torch::Tensor& actions, const torch::Tensor& taus,
                           IqnHead& head);

  torch::nn::Sequential phi{nullptr};
  torch::nn::Linear embed{nullptr}, merge{nullptr}, out{nullptr};
};
TORCH_MODULE(QuantileCritic);

// SAC critic: MLP(concat(s, a)) -> H -> H -> 1.
struct SacCriticImpl : torch::nn::Module {
  explicit SacCriticImpl(const NetworkOptions& options);
  // observations [B, D], actions [B, A] -> [B, 1].
  torch::Tensor forward(const torch::Tensor& observations, const torch::Tensor& actions);

  torch::nn::Sequential net{nullptr};
};
TORCH_MODULE(SacCritic);

// Population variances of target quantiles Zt [N, B, K'] (ALGORITHM.md step 4):
// epistemic mean_k Var_i, aleatoric mean_i Var_k, both [B].
torch::Tensor EpistemicUncertainty(const torch::Tensor& quantiles);
torch::Tensor AleatoricUncertainty(const torch::Tensor& quantiles);

// Copies every parameter of `from` into `to` (same architecture).
void CopyParameters(const torch::nn::Module& from, torch::nn::Module& to);
// to <- (1 - tau) to + tau from, parameter by parameter.
void SoftUpdate(const torch::nn::Module& from, torch::nn::Module& to, double tau);

// Reads module `key` of a checkpoint into `module`. InvalidArgument naming the
// tensor whose shape differs from the one `module` was built with: LibTorch's
// reader would take the file's shape, and the first update would fail on it.
absl::Status ReadModule(torch::serialize::InputArchive& archive, const std::string& key, torch::nn::Module& module);

// The module's parameters as named arrays, and back (names and shapes must
// match, values finite).
std::vector<NamedTensor> ToNamedTensors(const torch::nn::Module& module);
absl::Status LoadNamedTensors(const std::vector<NamedTensor>& tensors, torch::nn::Module& module);

// "PREFIX.NAME" of the module's first parameter holding a NaN or infinity; "" if none does.
std::string FirstNonFiniteParameter(const torch::nn::Module& module, const std::string& prefix);

// NetworkOptions as the JSON of a checkpoint's "network" entry (model/checkpoint_format.h).
std::string NetworkOptionsToJson(const NetworkOptions& options);
absl::StatusOr<NetworkOptions> NetworkOptionsFromJson(const std::string& json);

}  // namespace desac::model::internal
