#include "model/eigen_policy.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "fmt/format.h"
#include "fmt/ranges.h"

namespace desac::model {
namespace {

const NamedTensor* Find(const WeightsSnapshot& w, const std::string& name) {
  for (const NamedTensor& t : w.tensors) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

}  // namespace

absl::StatusOr<EigenPolicy> EigenPolicy::FromWeights(const NetworkOptions& o, const WeightsSnapshot& w) {
  EigenPolicy p;
  p.action_size_ = o.action_size;
  p.observation_size_ = o.observation_size;
  p.version_ = w.version;
  // The names of model::Actor: trunk.{0,2,...} are the Linear layers between ReLUs.
  const auto layer = [&](const std::string& name, int out, int in) -> absl::StatusOr<Layer> {
    const NamedTensor* weight = Find(w, name + ".weight");
    const NamedTensor* bias = Find(w, name + ".bias");
    if (weight == nullptr || bias == nullptr) {
      return absl::InvalidArgumentError(fmt::format("policy weights lack {}.weight or {}.bias", name, name));
    }
    for (const auto& [t, shape] :
         {std::pair{weight, std::vector<int64_t>{out, in}}, std::pair{bias, std::vector<int64_t>{out}}}) {
      if (t->shape != shape) {
        return absl::InvalidArgumentError(fmt::format("policy weight {} has shape [{}], expected [{}]", t->name,
                                                      fmt::join(t->shape, ", "), fmt::join(shape, ", ")));
      }
      const size_t count = t->name == name + ".weight" ? static_cast<size_t>(out) * in : static_cast<size_t>(out);
      if (t->values.size() != count) {
        return absl::InvalidArgumentError(
            fmt::format("policy weight {} holds {} values, its shape needs {}", t->name, t->values.size(), count));
      }
      if (const std::string bad = FirstNonFinite(*t); !bad.empty()) return absl::InvalidArgumentError(bad);
    }
    Layer l;
    l.weight = Eigen::Map<const Matrix>(weight->values.data(), out, in);
    l.bias = Eigen::Map<const Eigen::RowVectorXf>(bias->values.data(), out);
    return l;
  };
  int width = o.observation_size;
  for (int i = 0; i < o.layers; ++i) {
    absl::StatusOr<Layer> l = layer(fmt::format("trunk.{}", 2 * i), o.hidden, width);
    if (!l.ok()) return l.status();
    p.trunk_.push_back(std::move(*l));
    width = o.hidden;
  }
  absl::StatusOr<Layer> head = layer("head", 2 * o.action_size, width);
  if (!head.ok()) return head.status();
  p.head_ = std::move(*head);
  const size_t expected = 2 * (static_cast<size_t>(o.layers) + 1);
  if (w.tensors.size() != expected) {
    return absl::InvalidArgumentError(
        fmt::format("policy weights hold {} tensors, the actor has {}", w.tensors.size(), expected));
  }
  return p;
}

void EigenPolicy::Forward(const float* observations, int64_t n, float* mu, float* log_std) {
  hidden_ = Eigen::Map<const Matrix>(observations, n, observation_size_);
  for (const Layer& l : trunk_) {
    out_.noalias() = hidden_ * l.weight.transpose();
    hidden_ = (out_.rowwise() + l.bias).cwiseMax(0.0f);
  }
  out_.noalias() = hidden_ * head_.weight.transpose();
  out_.rowwise() += head_.bias;
  const int a = action_size_;
  Eigen::Map<Matrix>(mu, n, a) = out_.leftCols(a);
  Eigen::Map<Matrix>(log_std, n, a) = out_.rightCols(a).cwiseMax(-20.0f).cwiseMin(2.0f);
}

void EigenPolicy::ActDeterministic(const float* observations, int64_t n, float* actions) {
  log_std_.resize(static_cast<size_t>(n) * action_size_);
  Forward(observations, n, actions, log_std_.data());
  for (int64_t i = 0; i < n * action_size_; ++i) actions[i] = std::tanh(actions[i]);
}

void EigenPolicy::ActWithNoise(const float* observations, const float* noise, int64_t n, float* actions) {
  log_std_.resize(static_cast<size_t>(n) * action_size_);
  Forward(observations, n, actions, log_std_.data());
  for (int64_t i = 0; i < n * action_size_; ++i) actions[i] = std::tanh(actions[i] + std::exp(log_std_[i]) * noise[i]);
}

}  // namespace desac::model
