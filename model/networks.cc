#include "model/networks.h"

#include <torch/torch.h>

#include <cmath>

#include "common/spaces.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::model::internal {

torch::nn::Sequential MakeMlp(int in, int hidden, int layers, int out) {
  torch::nn::Sequential mlp;
  int width = in;
  for (int l = 0; l < layers; ++l) {
    mlp->push_back(torch::nn::Linear(width, hidden));
    mlp->push_back(torch::nn::ReLU());
    width = hidden;
  }
  if (out > 0) mlp->push_back(torch::nn::Linear(width, out));
  return mlp;
}

ActorImpl::ActorImpl(const NetworkOptions& o) {
  trunk = register_module("trunk", MakeMlp(kObservationSize, o.hidden, o.layers, 0));
  head = register_module("head", torch::nn::Linear(o.hidden, 2 * kActionSize));
}

std::pair<torch::Tensor, torch::Tensor> ActorImpl::forward(const torch::Tensor& observations) {
  const torch::Tensor h = head->forward(trunk->forward(observations));
  return {h.slice(1, 0, kActionSize), h.slice(1, kActionSize, 2 * kActionSize).clamp(-20.0, 2.0)};
}

torch::Tensor TanhGaussianLogProb(const torch::Tensor& u, const torch::Tensor& mu,
                                  const torch::Tensor& log_std) {
  const double half_log_two_pi = 0.5 * std::log(2.0 * M_PI);
  const torch::Tensor z = (u - mu) * torch::exp(-log_std);
  const torch::Tensor gaussian = -0.5 * z * z - log_std - half_log_two_pi;
  const torch::Tensor log_det = 2.0 * (std::log(2.0) - u - torch::nn::functional::softplus(-2.0 * u));
  return (gaussian - log_det).sum(1, /*keepdim=*/true);
}

PolicySample SamplePolicy(Actor& actor, const torch::Tensor& observations,
                          at::Generator& generator) {
  auto [mu, log_std] = actor->forward(observations);
  const torch::Tensor eps = at::normal(0.0, 1.0, mu.sizes(), generator);
  const torch::Tensor u = mu + torch::exp(log_std) * eps;
  return {torch::tanh(u), TanhGaussianLogProb(u, mu, log_std)};
}

torch::Tensor CosineFeatures(const torch::Tensor& taus, int embedding) {
  const torch::Tensor j = torch::arange(embedding, taus.options());
  return torch::cos(M_PI * taus.unsqueeze(-1) * j);
}

QuantileCriticImpl::QuantileCriticImpl(const NetworkOptions& o) {
  phi = register_module("phi", MakeMlp(kObservationSize + kActionSize, o.hidden, o.layers, 0));
  embed = register_module("embed", torch::nn::Linear(o.embedding, o.hidden));
  merge = register_module("merge", torch::nn::Linear(o.hidden, o.hidden));
  out = register_module("out", torch::nn::Linear(o.hidden, 1));
}

torch::Tensor QuantileCriticImpl::forward(const torch::Tensor& observations,
                                          const torch::Tensor& actions,
                                          const torch::Tensor& cosine_features) {
  const torch::Tensor state = phi->forward(torch::cat({observations, actions}, 1));  // [B, H]
  const torch::Tensor e = torch::relu(embed->forward(cosine_features));             // [B, K, H]
  const torch::Tensor h = torch::relu(merge->forward(state.unsqueeze(1) * e));
  return out->forward(h).squeeze(-1);  // [B, K]
}

SacCriticImpl::SacCriticImpl(const NetworkOptions& o) {
  net = register_module("net", MakeMlp(kObservationSize + kActionSize, o.hidden, o.layers, 1));
}

torch::Tensor SacCriticImpl::forward(const torch::Tensor& observations,
                                     const torch::Tensor& actions) {
  return net->forward(torch::cat({observations, actions}, 1));
}

torch::Tensor EpistemicUncertainty(const torch::Tensor& quantiles) {
  return quantiles.var(0, /*unbiased=*/false).mean(-1);
}

torch::Tensor AleatoricUncertainty(const torch::Tensor& quantiles) {
  return quantiles.var(2, /*unbiased=*/false).mean(0);
}

void CopyParameters(const torch::nn::Module& from, torch::nn::Module& to) {
  torch::NoGradGuard no_grad;
  const auto source = from.parameters();
  auto target = to.parameters();
  for (size_t i = 0; i < source.size(); ++i) target[i].copy_(source[i]);
}

void SoftUpdate(const torch::nn::Module& from, torch::nn::Module& to, double tau) {
  torch::NoGradGuard no_grad;
  const auto source = from.parameters();
  auto target = to.parameters();
  for (size_t i = 0; i < source.size(); ++i) target[i].mul_(1.0 - tau).add_(source[i], tau);
}

std::vector<NamedTensor> ToNamedTensors(const torch::nn::Module& module) {
  std::vector<NamedTensor> out;
  for (const auto& item : module.named_parameters()) {
    const torch::Tensor t = item.value().detach().to(torch::kFloat32).contiguous();
    NamedTensor named;
    named.name = item.key();
    named.shape = t.sizes().vec();
    named.values.assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
    out.push_back(std::move(named));
  }
  return out;
}

absl::Status LoadNamedTensors(const std::vector<NamedTensor>& tensors, torch::nn::Module& module) {
  torch::NoGradGuard no_grad;
  auto params = module.named_parameters();
  if (tensors.size() != params.size()) {
    return absl::InvalidArgumentError(fmt::format("weights: {} tensors for a network of {}",
                                                  tensors.size(), params.size()));
  }
  for (const NamedTensor& t : tensors) {
    torch::Tensor* p = params.find(t.name);
    if (p == nullptr) return absl::InvalidArgumentError(fmt::format("weights: unknown tensor '{}'", t.name));
    if (p->sizes().vec() != t.shape || static_cast<int64_t>(t.values.size()) != p->numel()) {
      return absl::InvalidArgumentError(
          fmt::format("weights: tensor '{}' has shape [{}] ({} values), the network wants [{}]",
                      t.name, fmt::join(t.shape, ", "), t.values.size(), fmt::join(p->sizes(), ", ")));
    }
    p->copy_(torch::from_blob(const_cast<float*>(t.values.data()), p->sizes(), torch::kFloat32));
  }
  return absl::OkStatus();
}

std::string NetworkOptionsToJson(const NetworkOptions& o) {
  return nlohmann::json{{"algo", AlgoName(o.algo)},
                        {"critics", o.critics},
                        {"hidden", o.hidden},
                        {"layers", o.layers},
                        {"embedding", o.embedding}}
      .dump();
}

absl::StatusOr<NetworkOptions> NetworkOptionsFromJson(const std::string& text) {
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    NetworkOptions o;
    absl::StatusOr<Algo> algo = ParseAlgo(j.at("algo").get<std::string>());
    if (!algo.ok()) return algo.status();
    o.algo = *algo;
    o.critics = j.at("critics").get<int>();
    o.hidden = j.at("hidden").get<int>();
    o.layers = j.at("layers").get<int>();
    o.embedding = j.at("embedding").get<int>();
    if (auto s = o.Validate(); !s.ok()) return s;
    return o;
  } catch (const nlohmann::json::exception& e) {
    return absl::InvalidArgumentError(fmt::format("network options: {}", e.what()));
  }
}

std::string CriticKey(int i) { return fmt::format("critic.{}", i); }
std::string TargetKey(int i) { return fmt::format("target.{}", i); }

}  // namespace desac::model::internal
