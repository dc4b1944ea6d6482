#include "model/agent.h"

#include <torch/script.h>
#include <torch/torch.h>

#include <filesystem>

#include "fmt/format.h"
#include "model/checkpoint_file.h"
#include "model/checkpoint_format.h"
#include "model/networks.h"
#include "nlohmann/json.hpp"

namespace desac::model {

using internal::Actor;
using internal::QuantileCritic;

void SetTorchThreads(int threads) { at::set_num_threads(threads); }

int TorchThreads() { return at::get_num_threads(); }

struct Agent::Impl {
  NetworkOptions options;
  Actor actor{nullptr};
  std::vector<QuantileCritic> critics;  // DESAC checkpoints only
  at::Generator generator;
  int64_t version = 0;
  int quantiles = 0;  // K of the checkpoint's learner (quantile critics only)
};

Agent::Agent(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Agent::~Agent() = default;

absl::StatusOr<std::unique_ptr<Agent>> Agent::Create(const NetworkOptions& options, uint64_t seed) {
  if (auto s = options.Validate(); !s.ok()) return s;
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->actor = Actor(options);
  impl->actor->eval();
  impl->generator = at::detail::createCPUGenerator(seed);
  return std::unique_ptr<Agent>(new Agent(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<Agent>> Agent::Load(const std::string& path, uint64_t seed) {
  if (auto s = VerifyCheckpointFile(path); !s.ok()) return s;
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    c10::IValue network_json;
    if (!archive.try_read(checkpoint::kNetwork, network_json)) {
      return absl::InvalidArgumentError(fmt::format("'{}' is not a desac checkpoint", path));
    }
    absl::StatusOr<NetworkOptions> options = internal::NetworkOptionsFromJson(network_json.toStringRef());
    if (!options.ok()) return options.status();
    absl::StatusOr<std::unique_ptr<Agent>> agent = Create(*options, seed);
    if (!agent.ok()) return agent.status();
    Impl& impl = *(*agent)->impl_;
    if (auto s = internal::ReadModule(archive, checkpoint::kActor, *impl.actor); !s.ok()) {
      return absl::InvalidArgumentError(fmt::format("cannot use checkpoint '{}': {}", path, std::string(s.message())));
    }
    c10::IValue version;
    if (archive.try_read(checkpoint::kPolicyVersion, version)) impl.version = version.toInt();
    if (Info(options->algo).quantile_critics) {
      c10::IValue learner_json;
      const nlohmann::json learner = archive.try_read(checkpoint::kLearner, learner_json)
                                         ? nlohmann::json::parse(learner_json.toStringRef(), nullptr, false)
                                         : nlohmann::json();
      if (!learner.is_object() || !learner.contains(checkpoint::kLearnerQuantiles) ||
          !learner[checkpoint::kLearnerQuantiles].is_number_integer() ||
          learner[checkpoint::kLearnerQuantiles].get<int64_t>() < 1) {
        return absl::InvalidArgumentError(
            fmt::format("'{}' has quantile critics but no learner options giving their quantile count", path));
      }
      impl.quantiles = static_cast<int>(learner[checkpoint::kLearnerQuantiles].get<int64_t>());
      for (int i = 0; i < options->critics; ++i) {
        QuantileCritic critic(*options);
        if (auto s = internal::ReadModule(archive, checkpoint::CriticKey(i), *critic); !s.ok()) {
          return absl::InvalidArgumentError(
              fmt::format("cannot use checkpoint '{}': {}", path, std::string(s.message())));
        }
        critic->eval();
        impl.critics.push_back(critic);
      }
    }
    // Saved non-finite (by a build that did not check), they would act as NaN.
    std::string bad = internal::FirstNonFiniteParameter(*impl.actor, "actor");
    for (size_t i = 0; i < impl.critics.size() && bad.empty(); ++i) {
      bad = internal::FirstNonFiniteParameter(*impl.critics[i], checkpoint::CriticKey(static_cast<int>(i)));
    }
    if (!bad.empty()) {
      return absl::InvalidArgumentError(fmt::format("cannot use checkpoint '{}': tensor {} is not finite", path, bad));
    }
    return agent;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(fmt::format("cannot read checkpoint '{}': {}", path, e.what_without_backtrace()));
  }
}

absl::Status Agent::SetPolicyWeights(const WeightsSnapshot& weights) {
  if (auto s = internal::LoadNamedTensors(weights.tensors, *impl_->actor); !s.ok()) return s;
  impl_->version = weights.version;
  return absl::OkStatus();
}

int64_t Agent::policy_version() const { return impl_->version; }

void Agent::Act(const float* observations, int64_t n, bool deterministic, float* actions) {
  torch::NoGradGuard no_grad;
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(observations), {n, impl_->options.observation_size}, torch::kFloat32);
  torch::Tensor a;
  if (deterministic) {
    a = torch::tanh(impl_->actor->forward(obs).first);
  } else {
    a = internal::SamplePolicy(impl_->actor, obs, impl_->generator).action;
  }
  a = a.contiguous();
  std::copy_n(a.data_ptr<float>(), n * impl_->options.action_size, actions);
}

void Agent::Reseed(uint64_t seed) { impl_->generator = at::detail::createCPUGenerator(seed); }

bool Agent::has_uncertainty() const { return !impl_->critics.empty(); }

absl::Status Agent::Uncertainty(const float* observations, const float* actions, int64_t n, float* epistemic,
                                float* aleatoric) {
  const int quantiles = impl_->quantiles;
  if (impl_->critics.empty()) {
    return absl::FailedPreconditionError("uncertainty needs the quantile critics of a DESAC checkpoint");
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(observations), {n, impl_->options.observation_size}, torch::kFloat32);
  const torch::Tensor act =
      torch::from_blob(const_cast<float*>(actions), {n, impl_->options.action_size}, torch::kFloat32);
  const torch::Tensor taus = ((torch::arange(quantiles, torch::kFloat32) + 0.5) / quantiles).expand({n, quantiles});
  const torch::Tensor features = internal::CosineFeatures(taus, impl_->options.embedding);
  std::vector<torch::Tensor> z;
  for (QuantileCritic& critic : impl_->critics) z.push_back(critic->forward(obs, act, features));
  const torch::Tensor stacked = torch::stack(z);
  const torch::Tensor ue = internal::EpistemicUncertainty(stacked).contiguous();
  const torch::Tensor ua = internal::AleatoricUncertainty(stacked).contiguous();
  std::copy_n(ue.data_ptr<float>(), n, epistemic);
  std::copy_n(ua.data_ptr<float>(), n, aleatoric);
  return absl::OkStatus();
}

const NetworkOptions& Agent::options() const { return impl_->options; }

absl::Status Agent::ExportTorchScript(const std::string& path) const {
  try {
    torch::jit::Module module("DesacPolicy");
    std::string body = "def forward(self, obs):\n    h = obs\n";
    for (const auto& item : impl_->actor->named_parameters()) {
      std::string name = item.key();
      std::replace(name.begin(), name.end(), '.', '_');
      module.register_parameter(name, item.value().detach().clone(), /*is_buffer=*/false);
    }
    // trunk.0, trunk.2, ...: Linear layers with ReLU between (MakeMlp's layout).
    for (int l = 0; l < impl_->options.layers; ++l) {
      body +=
          fmt::format("    h = torch.relu(torch.addmm(self.trunk_{0}_bias, h, self.trunk_{0}_weight.t()))\n", 2 * l);
    }
    body += fmt::format(
        "    out = torch.addmm(self.head_bias, h, self.head_weight.t())\n"
        "    return torch.tanh(out[:, 0:{}])\n",
        impl_->options.action_size);
    module.define(body);
    module.save(path);
    return absl::OkStatus();
  } catch (const c10::Error& e) {
    return absl::UnavailableError(
        fmt::format("cannot export a TorchScript policy to '{}': {}", path, e.what_without_backtrace()));
  }
}

}  // namespace desac::model
