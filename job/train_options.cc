#include "job/train_options.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "common/option_table.h"
#include "common/random.h"
#include "env/curriculum.h"
#include "env/env_file.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::job {
namespace {

constexpr uint64_t kReplayStream = 0x7265706c6179ULL;

// Chosen by measurement for a DESAC run of about 15 minutes on 2 cores;
// docs/RESULTS.md has the runs behind each choice.
void ApplyFast(TrainOptions* o) {
  o->learner.actor_lr = 3e-4;
  o->learner.critic_lr = 1e-3;  // values of ~100 need a faster critic than 1e-4
  o->learner.alpha_lr = 3e-4;
  o->learner.tau = 0.02;      // the terminal reward propagates 4x faster
  o->learner.quantiles = 16;  // half the cost of K = 32
  o->learner.target_quantiles = 16;
  o->updates = 50'000;
  o->curriculum = "1@0,4@12500,9@25000";
  o->samples_per_insert = 64.0;  // 4 env steps per update
  o->log_every = 500;
  o->checkpoint_every = 5'000;
  o->eval_every = 2'500;
}

// The networks' input and output sizes: the environment's.
void SizeNetworks(TrainOptions* o) {
  const EnvSpec spec = o->Spec();
  o->learner.network.observation_size = spec.observation_size;
  o->learner.network.action_size = spec.action_size;
}

// The radar's knobs (env/radar_option_table.h) by key.
nlohmann::json RadarKnobsJson(env::RadarEnvOptions radar) {
  nlohmann::json j = nlohmann::json::object();
  env::ForEachEnvOption(
      radar, [&](const common::OptionInfo& info, auto&& field) { j[info.key] = common::OptionToJson(field); });
  return j;
}

// Stable-Baselines3's SAC defaults (sac.py: learning rate 3e-4, gamma 0.99,
// tau 0.005, batch 256, one gradient step per env step, ent_coef "auto"
// starting at 1 with target entropy -(action size)), for an environment
// without a curriculum; the budget and evaluation cadence are ours.
void ApplySb3(TrainOptions* o) {
  o->curriculum = "none";
  o->learner.actor_lr = 3e-4;
  o->learner.critic_lr = 3e-4;
  o->learner.alpha_lr = 3e-4;
  o->learner.gamma = 0.99;
  o->learner.tau = 0.005;
  o->learner.initial_alpha = 1.0;
  o->learner.batch_size = 256;
  o->updates = 50'000;
  o->samples_per_insert = 256.0;  // train_freq 1, gradient_steps 1: one update per env step
  o->replay_capacity = 100'000;
  // SB3's learning_starts is 100 random steps; ours cannot start below one batch.
  o->warmup_steps = 256;
  o->min_replay_size = 256;
  o->push_every = 16;  // a new policy for each step of an actor's 16 environments
  o->log_every = 1'000;
  o->checkpoint_every = 5'000;
  o->eval_every = 5'000;
  o->eval_episodes_periodic = 20;
  o->eval_episodes = 100;
}

// Pendulum-v1 as rl-baselines3-zoo trains SAC on it (hyperparams/sac.yml:
// 20,000 steps, learning rate 1e-3), the rest SB3's defaults (ApplySb3).
void ApplyPendulum(TrainOptions* o) {
  ApplySb3(o);
  o->env.name = "pendulum";
  o->learner.actor_lr = 1e-3;  // rl-zoo, one rate for all three
  o->learner.critic_lr = 1e-3;
  o->learner.alpha_lr = 1e-3;
  o->updates = 20'000;           // rl-zoo's budget
  o->replay_capacity = 100'000;  // holds the whole run, as SB3's 1e6 does
}

// What each preset trains, for the error that names another environment.
struct PresetEnvs {
  const char* preset;
  const char* trains;
  bool (*fits)(const env::EnvOptions&);
};
const PresetEnvs kPresetEnvs[] = {
    {"fast", "env radar", &env::IsRadar},
    {"fast-paper-lr", "env radar", &env::IsRadar},
    {"paper", "env radar", &env::IsRadar},
    {"pendulum", "env pendulum", [](const env::EnvOptions& e) { return e.name == "pendulum" && !e.external; }},
    {"sb3", "any environment but the radar", [](const env::EnvOptions& e) { return !env::IsRadar(e); }},
};

}  // namespace

absl::Status TrainOptions::Validate() const {
  if (auto s = learner.Validate(); !s.ok()) return s;
  if (auto s = env::ValidateEnvOptions(env); !s.ok()) return s;
  const model::NetworkOptions& n = learner.network;
  if (auto s = Spec().CheckSameShape({"the networks", n.observation_size, n.action_size}); !s.ok()) return s;
  if (env::IsRadar(env)) {
    absl::StatusOr<env::Curriculum> c = env::Curriculum::Parse(curriculum);
    if (!c.ok()) return c.status();
    if (c->is_none()) return absl::InvalidArgumentError("train option curriculum: the radar needs one, not none");
  } else {
    if (curriculum != "none") {
      return absl::InvalidArgumentError(
          fmt::format("train option curriculum is the radar's detection scale; env {} takes \"none\", got '{}'",
                      env.name, curriculum));
    }
    const nlohmann::json defaults = RadarKnobsJson({}), given = RadarKnobsJson(env.radar);
    for (const auto& [key, value] : defaults.items()) {
      if (given[key] != value) {
        return absl::InvalidArgumentError(
            fmt::format("train option {} is the radar's; env {} has none", key, env.name));
      }
    }
  }
  absl::Status status;
  TrainOptions copy = *this;  // the table visits mutable fields
  ForEachTrainOption(copy, [&](const common::OptionInfo& info, auto&& field) {
    if (status.ok()) status = common::CheckOptionRange(info, field, "train");
  });
  if (!status.ok()) return status;
  const std::pair<bool, const char*> checks[] = {
      {replay_capacity >= learner.batch_size, "replay_capacity must hold at least one batch"},
      {min_replay_size >= learner.batch_size && min_replay_size <= replay_capacity,
       "min_replay_size must be in [batch_size, replay_capacity]"},
  };
  for (const auto& [ok, what] : checks) {
    if (!ok) return absl::InvalidArgumentError(fmt::format("train option {}", what));
  }
  if (ResolvedErrorBuffer() < learner.batch_size + samples_per_insert * envs_per_actor && samples_per_insert > 0) {
    return absl::InvalidArgumentError(
        fmt::format("train option error_buffer ({}) must cover one batch ({}) plus one actor step "
                    "(samples_per_insert x envs_per_actor = {})",
                    ResolvedErrorBuffer(), learner.batch_size, samples_per_insert * envs_per_actor));
  }
  return absl::OkStatus();
}

TrainOptions::TrainOptions() { SizeNetworks(this); }

EnvSpec TrainOptions::Spec() const {
  absl::StatusOr<EnvSpec> spec = env::SpecOf(env);
  return spec.ok() ? *spec : EnvSpec{env.name, 0, 0};
}

env::OutputBounds TrainOptions::Bounds() const {
  absl::StatusOr<env::OutputBounds> bounds = env::OutputBoundsOf(env);
  return bounds.ok() ? *bounds : env::OutputBounds{};
}

double TrainOptions::ResolvedErrorBuffer() const {
  if (error_buffer > 0) return error_buffer;
  return 16.0 * std::max<double>(learner.batch_size, samples_per_insert * envs_per_actor);
}

replay::ReplayBufferOptions TrainOptions::ReplayOptions() const {
  replay::ReplayBufferOptions r;
  r.spec = Spec();
  r.capacity = replay_capacity;
  r.seed = common::DeriveSeed({learner.seed, kReplayStream});
  r.limiter.samples_per_insert = samples_per_insert;
  r.limiter.min_size_to_sample = min_replay_size;
  r.limiter.error_buffer = ResolvedErrorBuffer();
  r.bounds = TransitionBoundsFor(Bounds());
  return r;
}

actor::ActorCoreOptions TrainOptions::ActorOptions(int id) const {
  actor::ActorCoreOptions a;
  a.network = learner.network;
  a.env = env;
  a.envs = envs_per_actor;
  a.seed = learner.seed;
  a.id = id;
  return a;
}

replay::TransitionBounds TransitionBoundsFor(const env::OutputBounds& b) {
  replay::TransitionBounds t;
  t.min_reward = replay::FloatBound(b.min_reward);
  t.max_reward = replay::FloatBound(b.max_reward);
  t.max_abs_observation = replay::FloatBound(b.max_abs_observation);
  return t;
}

const std::vector<std::string>& PresetNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const PresetEnvs& p : kPresetEnvs) n.emplace_back(p.preset);
    return n;
  }();
  return names;
}

absl::StatusOr<std::string> DefaultPreset(const env::EnvOptions& env) {
  if (auto spec = env::SpecOf(env); !spec.ok()) return spec.status();
  if (env::IsRadar(env)) return std::string("fast");
  return env::IsExternal(env) ? std::string("sb3") : env.name;
}

absl::StatusOr<TrainOptions> PresetOptionsFor(std::string_view preset, const env::EnvOptions& env) {
  absl::StatusOr<std::string> own = DefaultPreset(env);
  if (!own.ok()) return absl::InvalidArgumentError(fmt::format("--env: {}", std::string(own.status().message())));
  absl::StatusOr<TrainOptions> o = PresetOptions(preset.empty() ? *own : preset);
  if (!o.ok()) return o.status();
  for (const PresetEnvs& p : kPresetEnvs) {
    if (p.preset != o->preset || p.fits(env)) continue;
    return absl::InvalidArgumentError(
        fmt::format("preset {} trains {}, not {} (its preset: {})", o->preset, p.trains, env.name, *own));
  }
  o->env = env;
  SizeNetworks(&*o);
  if (o->preset == "sb3") o->learner.target_entropy = -o->learner.network.action_size;  // SB3's -(action size)
  return o;
}

absl::StatusOr<TrainOptions> PresetOptions(std::string_view name) {
  TrainOptions o;
  o.preset = std::string(name);
  if (name == "paper") return o;  // every default is the paper's
  if (name == "fast" || name == "fast-paper-lr") {
    ApplyFast(&o);
    if (name == "fast-paper-lr") {
      // The fast budget with Table 2's learning rates and tau: does slow
      // learning on a short budget make the paper's SAC unsafe?
      const learner::LearnerOptions paper;
      o.learner.actor_lr = paper.actor_lr;
      o.learner.critic_lr = paper.critic_lr;
      o.learner.alpha_lr = paper.alpha_lr;
      o.learner.tau = paper.tau;
    }
    return o;
  }
  if (name == "pendulum" || name == "sb3") {
    if (name == "pendulum") {
      ApplyPendulum(&o);
    } else {
      ApplySb3(&o);
      o.env.name = "pendulum";  // until PresetOptionsFor sets the environment: any but the radar
    }
    SizeNetworks(&o);
    return o;
  }
  return absl::InvalidArgumentError(
      fmt::format("unknown preset '{}': expected {}", name, fmt::join(PresetNames(), ", ")));
}

nlohmann::json EnvJson(const env::EnvOptions& options) {
  nlohmann::json j = {{"env", options.name}};
  if (env::IsRadar(options)) j.update(RadarKnobsJson(options.radar));
  if (env::IsExternal(options)) j["env_spec"] = env::ExternalEnvToJson(*options.external);
  return j;
}

void to_json(nlohmann::json& j, const TrainOptions& options) {
  TrainOptions o = options;
  j = nlohmann::json::object();
  ForEachTrainOption(o,
                     [&](const common::OptionInfo& info, auto&& field) { j[info.key] = common::OptionToJson(field); });
  if (env::IsExternal(o.env)) j["env_spec"] = env::ExternalEnvToJson(*o.env.external);
  j["learner"] = o.learner;
}

absl::Status FromJson(const nlohmann::json& j, TrainOptions* o) {
  if (!j.is_object()) return absl::InvalidArgumentError("train options must be a JSON object");
  // Before "env", which may name it.
  if (j.contains("env_spec")) {
    absl::StatusOr<env::ExternalEnv> e = env::ExternalEnvFromJson(j["env_spec"]);
    if (!e.ok()) return e.status();
    o->env.name = e->spec.name;
    o->env.external = std::move(*e);
  }
  for (const auto& [key, value] : j.items()) {
    if (key == "env_spec" || key == "provenance") continue;  // provenance: what wrote a run's config.json
    if (key == "learner") {
      if (auto s = FromJson(value, &o->learner); !s.ok()) return s;
      continue;
    }
    const absl::Status s = common::AssignJsonOption([&](auto&& f) { ForEachTrainOption(*o, f); }, key, value, "train");
    if (!s.ok()) return absl::InvalidArgumentError(s.message());
  }
  if (!env::IsExternal(o->env)) o->env.external.reset();  // "env" chose a built-in one
  SizeNetworks(o);                                        // the sizes are the environment's, not options
  return o->Validate();
}

}  // namespace desac::job
