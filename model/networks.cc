#include "model/networks.h"

#include <torch/torch.h>

#include <cmath>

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

ActorImpl::ActorImpl(const NetworkOptions& o) : action_size(o.action_size) {
  trunk = register_module("trunk", MakeMlp(o.observation_size, o.hidden, o.layers, 0));
  head = register_module("head", torch::nn::Linear(o.hidden, 2 * o.action_size));
}

std::pair<torch::Tensor, torch::Tensor> ActorImpl::forward(const torch::Tensor& observations) {
  const torch::Tensor h = head->forward(trunk->forward(observations));
  return {h.slice(1, 0, action_size), h.slice(1, action_size, 2 * action_size).clamp(-20.0, 2.0)};
}

torch::Tensor TanhGaussianLogProb(const torch::Tensor& u, const torch::Tensor& mu, const torch::Tensor& log_std) {
  const double half_log_two_pi = 0.5 * std::log(2.0 * M_PI);
  const torch::Tensor z = (u - mu) * torch::exp(-log_std);
  const torch::Tensor gaussian = -0.5 * z * z - log_std - half_log_two_pi;
  const torch::Tensor log_det = 2.0 * (std::log(2.0) - u - torch::nn::functional::softplus(-2.0 * u));
  return (gaussian - log_det).sum(1, /*keepdim=*/true);
}

PolicySample SamplePolicy(Actor& actor, const torch::Tensor& observations, at::Generator& generator) {
  auto [mu, log_std] = actor->forward(observations);
  const torch::Tensor eps = at::normal(0.0, 1.0, mu.sizes(), generator);
  const torch::Tensor u = mu + torch::exp(log_std) * eps;
  return {torch::tanh(u), TanhGaussianLogProb(u, mu, log_std), eps};
}

torch::Tensor CosineFeatures(const torch::Tensor& taus, int embedding) {
  const torch::Tensor t = taus.to(torch::kFloat64);
  const torch::Tensor j = torch::arange(embedding, t.options());
  return torch::cos(M_PI * t.unsqueeze(-1) * j).to(taus.scalar_type());
}

QuantileCriticImpl::QuantileCriticImpl(const NetworkOptions& o) {
  phi = register_module("phi", MakeMlp(o.observation_size + o.action_size, o.hidden, o.layers, 0));
  embed = register_module("embed", torch::nn::Linear(o.embedding, o.hidden));
  merge = register_module("merge", torch::nn::Linear(o.hidden, o.hidden));
  out = register_module("out", torch::nn::Linear(o.hidden, 1));
}

torch::Tensor QuantileCriticImpl::forward(const torch::Tensor& observations, const torch::Tensor& actions,
                                          const torch::Tensor& cosine_features) {
  const torch::Tensor state = phi->forward(torch::cat({observations, actions}, 1));  // [B, H]
  const torch::Tensor e = torch::relu(embed->forward(cosine_features));              // [B, K, H]
  const torch::Tensor h = torch::relu(merge->forward(state.unsqueeze(1) * e));
  return out->forward(h).squeeze(-1);  // [B, K]
}

namespace {

IqnHeadWeights HeadWeights(const QuantileCriticImpl& c) {
  IqnHeadWeights w;
  w.embedding = static_cast<int>(c.embed->weight.size(1));
  w.hidden = static_cast<int>(c.embed->weight.size(0));
  w.embed_weight = c.embed->weight.data_ptr<float>();
  w.embed_bias = c.embed->bias.data_ptr<float>();
  w.merge_weight = c.merge->weight.data_ptr<float>();
  w.merge_bias = c.merge->bias.data_ptr<float>();
  w.out_weight = c.out->weight.data_ptr<float>();
  w.out_bias = c.out->bias.item<float>();
  return w;
}

// Checks what the kernels assume: float, contiguous, the sizes they were given.
torch::Tensor Dense(const torch::Tensor& t, std::initializer_list<int64_t> shape) {
  TORCH_CHECK(t.sizes() == c10::IntArrayRef(shape), "fused critic: tensor of shape ", t.sizes(), ", expected ",
              c10::IntArrayRef(shape));
  return t.to(torch::kFloat32).contiguous();
}

// The loss's gradients are computed with its value, in one pass; backward
// scales them by the incoming gradient.
class FusedQuantileLossFunction : public torch::autograd::Function<FusedQuantileLossFunction> {
 public:
  // inputs: phi [B, H], the head's six parameters (as QuantileCriticImpl holds them).
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& phi,
                               const torch::Tensor& embed_w, const torch::Tensor& embed_b, const torch::Tensor& merge_w,
                               const torch::Tensor& merge_b, const torch::Tensor& out_w, const torch::Tensor& out_b,
                               const IqnHeadWeights& weights, const torch::Tensor& taus, const torch::Tensor& y,
                               double kappa, IqnHead* head) {
    const int64_t b = phi.size(0), k = taus.size(1), kt = y.size(1);
    const torch::Tensor p = Dense(phi.detach(), {b, weights.hidden});
    const torch::Tensor t = Dense(taus, {b, k}), yc = Dense(y.detach(), {b, kt});
    torch::Tensor g_ew = torch::zeros_like(embed_w), g_eb = torch::zeros_like(embed_b);
    torch::Tensor g_mw = torch::zeros_like(merge_w), g_mb = torch::zeros_like(merge_b);
    torch::Tensor g_ow = torch::zeros_like(out_w), g_ob = torch::zeros_like(out_b);
    torch::Tensor dphi = torch::empty_like(p);
    IqnHeadGradients grads{g_ew.data_ptr<float>(), g_eb.data_ptr<float>(), g_mw.data_ptr<float>(),
                           g_mb.data_ptr<float>(), g_ow.data_ptr<float>(), g_ob.data_ptr<float>()};
    const double loss = head->QuantileLossBackward(
        weights, p.data_ptr<float>(), t.data_ptr<float>(), static_cast<int>(b), static_cast<int>(k),
        yc.data_ptr<float>(), static_cast<int>(kt), static_cast<float>(kappa), grads, dphi.data_ptr<float>());
    ctx->save_for_backward({dphi, g_ew, g_eb, g_mw, g_mb, g_ow, g_ob});
    return torch::full({}, loss, phi.options());
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_output) {
    torch::autograd::variable_list out;
    for (const torch::Tensor& g : ctx->get_saved_variables()) out.push_back(g * grad_output[0]);
    for (int i = 0; i < 5; ++i) out.emplace_back();  // weights view, taus, y, kappa, head
    return out;
  }
};

class FusedMeanQFunction : public torch::autograd::Function<FusedMeanQFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& phi,
                               const IqnHeadWeights& weights, const torch::Tensor& taus, IqnHead* head) {
    const int64_t b = phi.size(0), k = taus.size(1);
    const torch::Tensor p = Dense(phi.detach(), {b, weights.hidden}), t = Dense(taus, {b, k});
    torch::Tensor q = torch::empty({b}, p.options()), dphi = torch::empty_like(p);
    head->MeanInputGradient(weights, p.data_ptr<float>(), t.data_ptr<float>(), static_cast<int>(b), static_cast<int>(k),
                            q.data_ptr<float>(), dphi.data_ptr<float>());
    ctx->save_for_backward({dphi});
    return q;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_output) {
    // q_b depends on phi_b alone: each row of d(sum q)/d phi scales by dL/dq_b.
    const torch::Tensor dphi = ctx->get_saved_variables()[0];
    return {dphi * grad_output[0].unsqueeze(1), torch::Tensor(), torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor QuantileCriticImpl::FusedForward(const torch::Tensor& observations, const torch::Tensor& actions,
                                               const torch::Tensor& taus, IqnHead& head) {
  torch::NoGradGuard no_grad;
  const IqnHeadWeights w = HeadWeights(*this);
  const int64_t b = observations.size(0), k = taus.size(1);
  const torch::Tensor p = Dense(phi->forward(torch::cat({observations, actions}, 1)), {b, w.hidden});
  const torch::Tensor t = Dense(taus, {b, k});
  torch::Tensor z = torch::empty({b, k}, p.options());
  head.Forward(w, p.data_ptr<float>(), t.data_ptr<float>(), static_cast<int>(b), static_cast<int>(k),
               z.data_ptr<float>());
  return z;
}

torch::Tensor QuantileCriticImpl::FusedQuantileLoss(const torch::Tensor& observations, const torch::Tensor& actions,
                                                    const torch::Tensor& taus, const torch::Tensor& y, double kappa,
                                                    IqnHead& head) {
  const torch::Tensor p = phi->forward(torch::cat({observations, actions}, 1));
  return FusedQuantileLossFunction::apply(p, embed->weight, embed->bias, merge->weight, merge->bias, out->weight,
                                          out->bias, HeadWeights(*this), taus, y, kappa, &head);
}

torch::Tensor QuantileCriticImpl::FusedMeanQ(const torch::Tensor& observations, const torch::Tensor& actions,
                                             const torch::Tensor& taus, IqnHead& head) {
  const torch::Tensor p = phi->forward(torch::cat({observations, actions}, 1));
  return FusedMeanQFunction::apply(p, HeadWeights(*this), taus, &head);
}

SacCriticImpl::SacCriticImpl(const NetworkOptions& o) {
  net = register_module("net", MakeMlp(o.observation_size + o.action_size, o.hidden, o.layers, 1));
}

torch::Tensor SacCriticImpl::forward(const torch::Tensor& observations, const torch::Tensor& actions) {
  return net->forward(torch::cat({observations, actions}, 1));
}

// Written out rather than Tensor::var, whose reduction over a short leading
// dimension took 1.1 ms on [2, 256, 32] here (these take 20 us).
torch::Tensor EpistemicUncertainty(const torch::Tensor& quantiles) {
  return (quantiles - quantiles.mean(0)).square().mean(0).mean(-1);
}

torch::Tensor AleatoricUncertainty(const torch::Tensor& quantiles) {
  return (quantiles - quantiles.mean(2, /*keepdim=*/true)).square().mean(2).mean(0);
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

absl::Status ReadModule(torch::serialize::InputArchive& archive, const std::string& key, torch::nn::Module& module) {
  std::vector<std::vector<int64_t>> built;
  for (const torch::Tensor& p : module.parameters()) built.push_back(p.sizes().vec());
  torch::serialize::InputArchive sub;
  archive.read(key, sub);
  module.load(sub);
  const auto named = module.named_parameters();
  for (size_t i = 0; i < named.size(); ++i) {
    if (named[i].value().sizes().vec() != built[i]) {
      return absl::InvalidArgumentError(fmt::format("tensor {}.{} has shape [{}], its network options give [{}]", key,
                                                    named[i].key(), fmt::join(named[i].value().sizes(), ", "),
                                                    fmt::join(built[i], ", ")));
    }
  }
  return absl::OkStatus();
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
    return absl::InvalidArgumentError(
        fmt::format("weights: {} tensors for a network of {}", tensors.size(), params.size()));
  }
  for (const NamedTensor& t : tensors) {
    torch::Tensor* p = params.find(t.name);
    if (p == nullptr) return absl::InvalidArgumentError(fmt::format("weights: unknown tensor '{}'", t.name));
    if (p->sizes().vec() != t.shape || static_cast<int64_t>(t.values.size()) != p->numel()) {
      return absl::InvalidArgumentError(
          fmt::format("weights: tensor '{}' has shape [{}] ({} values), the network wants [{}]", t.name,
                      fmt::join(t.shape, ", "), t.values.size(), fmt::join(p->sizes(), ", ")));
    }
    if (const std::string bad = FirstNonFinite(t); !bad.empty()) return absl::InvalidArgumentError(bad);
    p->copy_(torch::from_blob(const_cast<float*>(t.values.data()), p->sizes(), torch::kFloat32));
  }
  return absl::OkStatus();
}

std::string FirstNonFiniteParameter(const torch::nn::Module& module, const std::string& prefix) {
  for (const auto& p : module.named_parameters()) {
    if (!torch::isfinite(p.value()).all().item<bool>()) return prefix + "." + p.key();
  }
  return "";
}

std::string NetworkOptionsToJson(const NetworkOptions& o) {
  return nlohmann::json{{"algo", AlgoName(o.algo)},     {"observation_size", o.observation_size},
                        {"action_size", o.action_size}, {"critics", o.critics},
                        {"hidden", o.hidden},           {"layers", o.layers},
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
    // Checkpoints written before sizes were recorded are the radar's (5, 1).
    o.observation_size = j.value("observation_size", 5);
    o.action_size = j.value("action_size", 1);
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

}  // namespace desac::model::internal
