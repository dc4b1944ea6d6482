#include "learner/learner_options.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "common/json_fields.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::learner {
namespace {

int Cores() { return std::max(1u, std::thread::hardware_concurrency()); }

// One table of the plain fields drives both JSON directions.
template <typename F>
void ForEachField(LearnerOptions& o, F&& f) {
  f("critics", o.network.critics);
  f("hidden", o.network.hidden);
  f("layers", o.network.layers);
  f("embedding", o.network.embedding);
  f("quantiles", o.quantiles);
  f("target_quantiles", o.target_quantiles);
  f("gamma", o.gamma);
  f("tau", o.tau);
  f("actor_lr", o.actor_lr);
  f("critic_lr", o.critic_lr);
  f("alpha_lr", o.alpha_lr);
  f("adam_eps", o.adam_eps);
  f("initial_alpha", o.initial_alpha);
  f("target_entropy", o.target_entropy);
  f("beta", o.beta);
  f("epistemic_weight", o.epistemic_weight);
  f("aleatoric_weight", o.aleatoric_weight);
  f("huber_kappa", o.huber_kappa);
  f("batch_size", o.batch_size);
  f("seed", o.seed);
  f("workers", o.workers);
  f("mask_intrinsic_on_terminal", o.mask_intrinsic_on_terminal);
}

// Written by builds whose workers ran several torch threads each; read and ignored.
constexpr const char* kRetiredIntraOpThreads = "intra_op_threads";

absl::Status Check(bool ok, std::string_view what, double value) {
  if (ok) return absl::OkStatus();
  return absl::InvalidArgumentError(fmt::format("learner option {}, got {}", what, value));
}

}  // namespace

std::string_view IntrinsicAtName(IntrinsicAt at) { return at == IntrinsicAt::kCurrent ? "current" : "next"; }

absl::StatusOr<IntrinsicAt> ParseIntrinsicAt(std::string_view name) {
  if (name == "next") return IntrinsicAt::kNext;
  if (name == "current") return IntrinsicAt::kCurrent;
  return absl::InvalidArgumentError(fmt::format("unknown intrinsic_at '{}': expected next or current", name));
}

absl::Status LearnerOptions::Validate() const {
  if (auto s = network.Validate(); !s.ok()) return s;
  const std::pair<bool, std::pair<std::string_view, double>> checks[] = {
      {quantiles >= 1, {"quantiles must be >= 1", quantiles}},
      {target_quantiles >= 1, {"target_quantiles must be >= 1", target_quantiles}},
      {gamma >= 0 && gamma <= 1, {"gamma must be in [0, 1]", gamma}},
      {tau > 0 && tau <= 1, {"tau must be in (0, 1]", tau}},
      {actor_lr > 0, {"actor_lr must be > 0", actor_lr}},
      {critic_lr > 0, {"critic_lr must be > 0", critic_lr}},
      {alpha_lr >= 0, {"alpha_lr must be >= 0", alpha_lr}},
      {adam_eps > 0, {"adam_eps must be > 0", adam_eps}},
      {initial_alpha > 0 && std::isfinite(initial_alpha), {"initial_alpha must be > 0", initial_alpha}},
      {std::isfinite(target_entropy), {"target_entropy must be finite", target_entropy}},
      {beta > 0 && beta <= 1, {"beta must be in (0, 1]", beta}},
      {std::isfinite(epistemic_weight), {"epistemic_weight must be finite", epistemic_weight}},
      {std::isfinite(aleatoric_weight), {"aleatoric_weight must be finite", aleatoric_weight}},
      {huber_kappa >= 0, {"huber_kappa must be >= 0", huber_kappa}},
      {batch_size >= 1, {"batch_size must be >= 1", batch_size}},
      {workers >= 0, {"workers must be >= 0 (0 = automatic)", workers}},
  };
  for (const auto& [ok, what] : checks) {
    if (auto s = Check(ok, what.first, what.second); !s.ok()) return s;
  }
  return absl::OkStatus();
}

int LearnerOptions::ResolvedWorkers() const { return workers > 0 ? workers : std::min(network.critics, Cores()); }

void to_json(nlohmann::json& j, const LearnerOptions& options) {
  LearnerOptions o = options;
  j = nlohmann::json::object();
  j["algo"] = model::AlgoName(o.network.algo);
  ForEachField(o, [&](const char* name, auto& field) { j[name] = field; });
  j["intrinsic_at"] = IntrinsicAtName(o.intrinsic_at);
}

absl::Status FromJson(const nlohmann::json& j, LearnerOptions* o) {
  if (!j.is_object()) return absl::InvalidArgumentError("learner options must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key == "algo") {
      if (!value.is_string()) return absl::InvalidArgumentError("learner option algo must be a string");
      absl::StatusOr<model::Algo> algo = model::ParseAlgo(value.get<std::string>());
      if (!algo.ok()) return algo.status();
      o->network.algo = *algo;
      continue;
    }
    if (key == "intrinsic_at") {
      if (!value.is_string()) return absl::InvalidArgumentError("learner option intrinsic_at must be a string");
      absl::StatusOr<IntrinsicAt> at = ParseIntrinsicAt(value.get<std::string>());
      if (!at.ok()) return at.status();
      o->intrinsic_at = *at;
      continue;
    }
    if (key == kRetiredIntraOpThreads) continue;
    const absl::Status s = common::AssignJsonField([&](auto&& f) { ForEachField(*o, f); }, key, value, "learner");
    if (!s.ok()) return absl::InvalidArgumentError(s.message());
  }
  return o->Validate();
}

}  // namespace desac::learner
