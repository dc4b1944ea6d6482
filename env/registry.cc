#include "env/registry.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_join.h"
#include "env/vec_env.h"
#include "fmt/format.h"

namespace desac::env {
namespace {

struct Entry {
  std::string_view name;
  EnvSpec (*spec)();
  absl::Status (*validate)(const EnvOptions&);
  OutputBounds (*bounds)(const EnvOptions&);
  absl::StatusOr<std::unique_ptr<BatchEnv>> (*make)(const EnvOptions&, int64_t, uint64_t, uint64_t, uint64_t);
};

absl::StatusOr<std::unique_ptr<BatchEnv>> MakeRadar(const EnvOptions& o, int64_t n, uint64_t seed, uint64_t id,
                                                    uint64_t first) {
  absl::StatusOr<VecEnv> envs = VecEnv::Create(o.radar, n, seed, id, first);
  if (!envs.ok()) return envs.status();
  return std::unique_ptr<BatchEnv>(new VecEnv(std::move(*envs)));
}

absl::StatusOr<std::unique_ptr<BatchEnv>> MakePendulum(const EnvOptions& o, int64_t n, uint64_t seed, uint64_t id,
                                                       uint64_t first) {
  absl::StatusOr<PendulumVecEnv> envs = PendulumVecEnv::Create(o.pendulum, n, seed, id, first);
  if (!envs.ok()) return envs.status();
  return std::unique_ptr<BatchEnv>(new PendulumVecEnv(std::move(*envs)));
}

const std::vector<Entry>& Entries() {
  static const std::vector<Entry> entries = {
      {kRadar, &RadarSpec, [](const EnvOptions& o) { return o.radar.Validate(); },
       [](const EnvOptions& o) { return OutputBoundsOf(o.radar); }, &MakeRadar},
      {"pendulum", &PendulumSpec, [](const EnvOptions& o) { return o.pendulum.Validate(); },
       [](const EnvOptions& o) { return OutputBoundsOf(o.pendulum); }, &MakePendulum}};
  return entries;
}

bool Known(std::string_view name) {
  for (const Entry& e : Entries()) {
    if (e.name == name) return true;
  }
  return false;
}

absl::StatusOr<const Entry*> Find(std::string_view name) {
  for (const Entry& e : Entries()) {
    if (e.name == name) return &e;
  }
  return absl::InvalidArgumentError(
      fmt::format("unknown environment '{}' (known: {})", name, absl::StrJoin(EnvNames(), ", ")));
}

// `options` when it holds an external environment of its name, else null.
const ExternalEnv* ExternalOf(const EnvOptions& options) {
  return options.external && options.external->spec.name == options.name ? &*options.external : nullptr;
}

}  // namespace

absl::Status ExternalEnv::Validate() const {
  if (Known(spec.name)) {
    return absl::InvalidArgumentError(
        fmt::format("env spec name '{}' is a built-in environment's: use --env {}", spec.name, spec.name));
  }
  if (spec.name.empty()) return absl::InvalidArgumentError("env spec: name must not be empty");
  if (auto s = spec.Validate(); !s.ok())
    return absl::InvalidArgumentError(fmt::format("env spec: {}", std::string(s.message())));
  if (!(max_abs_observation > 0) || !std::isfinite(max_abs_observation)) {
    return absl::InvalidArgumentError(fmt::format("env spec '{}': max_abs_observation must be finite and > 0, got {}",
                                                  spec.name, max_abs_observation));
  }
  if (time_limit < 1) {
    return absl::InvalidArgumentError(
        fmt::format("env spec '{}': time_limit must be >= 1, got {}", spec.name, time_limit));
  }
  for (const std::optional<double>& r : {min_reward, max_reward}) {
    if (r && !std::isfinite(*r)) {
      return absl::InvalidArgumentError(fmt::format("env spec '{}': reward bounds must be finite", spec.name));
    }
  }
  if (min_reward && max_reward && *min_reward > *max_reward) {
    return absl::InvalidArgumentError(
        fmt::format("env spec '{}': min_reward {} is above max_reward {}", spec.name, *min_reward, *max_reward));
  }
  return absl::OkStatus();
}

OutputBounds ExternalEnv::Bounds() const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  OutputBounds b;
  b.min_reward = min_reward.value_or(-kInf);
  b.max_reward = max_reward.value_or(kInf);
  // An episode has 1 to time_limit steps.
  b.min_return = b.min_reward * (b.min_reward < 0 ? time_limit : 1);
  b.max_return = b.max_reward * (b.max_reward > 0 ? time_limit : 1);
  b.max_abs_observation = max_abs_observation;
  b.time_limit = time_limit;
  return b;
}

std::vector<std::string> EnvNames() {
  std::vector<std::string> names;
  for (const Entry& e : Entries()) names.emplace_back(e.name);
  return names;
}

absl::StatusOr<EnvSpec> FindEnvSpec(std::string_view name) {
  absl::StatusOr<const Entry*> e = Find(name);
  if (!e.ok()) return e.status();
  return (*e)->spec();
}

absl::StatusOr<EnvSpec> SpecOf(const EnvOptions& options) {
  if (const ExternalEnv* x = ExternalOf(options)) return x->spec;
  return FindEnvSpec(options.name);
}

bool IsExternal(const EnvOptions& options) { return ExternalOf(options) != nullptr; }

absl::Status ValidateEnvOptions(const EnvOptions& options) {
  if (const ExternalEnv* x = ExternalOf(options)) return x->Validate();
  absl::StatusOr<const Entry*> e = Find(options.name);
  if (!e.ok()) return e.status();
  return (*e)->validate(options);
}

absl::StatusOr<OutputBounds> OutputBoundsOf(const EnvOptions& options) {
  if (const ExternalEnv* x = ExternalOf(options)) return x->Bounds();
  absl::StatusOr<const Entry*> e = Find(options.name);
  if (!e.ok()) return e.status();
  return (*e)->bounds(options);
}

bool IsRadar(const EnvOptions& options) { return options.name == kRadar; }

absl::StatusOr<std::unique_ptr<BatchEnv>> MakeBatchEnv(const EnvOptions& options, int64_t num_envs, uint64_t run_seed,
                                                       uint64_t actor_id, uint64_t first_env_index) {
  if (IsExternal(options)) {
    return absl::FailedPreconditionError(fmt::format(
        "env {} comes from a spec file: only actors that bring it (python3 -m desac.actor) can step it", options.name));
  }
  absl::StatusOr<const Entry*> e = Find(options.name);
  if (!e.ok()) return e.status();
  return (*e)->make(options, num_envs, run_seed, actor_id, first_env_index);
}

}  // namespace desac::env
