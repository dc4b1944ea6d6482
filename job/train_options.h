// The options of a training job: the learner's, the environment's, the
// curriculum, replay and rate limiter, actors, logging, checkpoints and
// evaluation; the presets; and what follows from them (the replay buffer's
// settings, the bounds of a valid transition).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "actor/actor_core.h"
#include "common/option_table.h"
#include "env/radar_env.h"
#include "env/radar_option_table.h"
#include "env/registry.h"
#include "learner/learner_options.h"
#include "nlohmann/json_fwd.hpp"
#include "replay/replay_buffer.h"

namespace desac::job {

struct TrainOptions {
  // The defaults below, with the networks sized by Spec().
  TrainOptions();

  std::string preset = "fast";
  ::desac::learner::LearnerOptions learner;
  // The environment; the radar's detection_scale is set by the curriculum.
  env::EnvOptions env;
  // The radar's detection scale by update count, "SCALE@FIRST_UPDATE,...";
  // "none" for an environment without one.
  std::string curriculum = "1@0,4@200000,9@400000";
  int64_t updates = 1'000'000;
  int64_t replay_capacity = 150'000;
  // Env steps of uniformly random actions before the policy acts.
  int64_t warmup_steps = 5'000;
  // Rate limiter: transitions sampled per transition inserted (batch size x
  // updates per env step), the minimum size before the first update, and the
  // allowed drift (0 = 16 x max(batch, samples_per_insert)).
  double samples_per_insert = 256.0;
  int64_t min_replay_size = 5'000;
  double error_buffer = 0.0;
  int actor_threads = 1;  // 0: the actors are other processes
  int envs_per_actor = 16;
  // Weights go to the actors every push_every updates.
  int64_t push_every = 100;
  int64_t log_every = 1'000;
  int64_t checkpoint_every = 10'000;
  // Every checkpoint written at a multiple of checkpoint_every is also kept
  // as checkpoints/update-NNNNNNNNN.pt (learning curves from checkpoints).
  bool keep_checkpoints = false;
  // Updates skipped one after the other (a batch with values the environment
  // cannot produce, or a non-finite loss) before the run stops with an error.
  int64_t max_skipped_in_a_row = 100;
  // Final evaluation at the last curriculum stage's detection scale, of the
  // last checkpoint and of best.pt.
  int64_t eval_episodes = 1'000;
  int eval_threads = 0;  // 0 = cores
  // Every eval_every updates (0 = never) the deterministic policy flies
  // eval_episodes_periodic episodes at the final detection scale; see
  // BetterEvaluation for how best.pt is chosen from them.
  int64_t eval_every = 5'000;
  int64_t eval_episodes_periodic = 100;
  // For an environment only actors can step (one from a spec file), the
  // learner asks them for these evaluations and waits this long for an
  // answer before training goes on without it.
  int64_t eval_wait_seconds = 600;

  absl::Status Validate() const;
  // The environment the job trains in: its sizes size the networks and the
  // replay (an unknown name, which Validate refuses, has sizes 0).
  EnvSpec Spec() const;
  // What it can produce (all 0 for an unknown name).
  env::OutputBounds Bounds() const;
  double ResolvedErrorBuffer() const;
  // The replay buffer of this job: capacity, rate limiter, sampling seed and
  // the bounds of what an insert may hold. The same for `desac train`'s
  // in-process buffer and `desac replay --preset`.
  replay::ReplayBufferOptions ReplayOptions() const;
  // Actor thread `id`'s core (its network is the learner's).
  actor::ActorCoreOptions ActorOptions(int id) const;
};

// The table of TrainOptions: f(info, field) for every field but `learner`
// (LearnerOptions' own table, nested under "learner" in JSON), in JSON order.
// A field with a flag is a flag of `desac train` and `desac learner`;
// actor_threads and envs_per_actor only of `desac train` (IsEmbeddedOnly).
template <typename F>
void ForEachTrainOption(TrainOptions& o, F&& f) {
  using common::OptionInfo;
  f(OptionInfo{"preset"}, o.preset);
  std::vector<std::pair<std::string, std::string>> envs;
  for (const std::string& name : env::EnvNames()) envs.emplace_back(name, name);
  if (o.env.external) envs.emplace_back(o.env.external->spec.name, o.env.external->spec.name);
  f(OptionInfo{"env", "--env", "Environment (default: the preset's)"}, common::Choice<std::string>{o.env.name, envs});
  f(OptionInfo{"curriculum", "--curriculum", "Detection scale by update, e.g. 1@0,4@200000,9@400000"}, o.curriculum);
  f(OptionInfo{"updates", "--updates", "Learner updates (default: the preset's)", 1, 1e9}, o.updates);
  f(OptionInfo{"replay_capacity", nullptr, nullptr, 1, 1e10}, o.replay_capacity);
  f(OptionInfo{"warmup_steps", nullptr, nullptr, 0}, o.warmup_steps);
  f(OptionInfo{"samples_per_insert", nullptr, nullptr, 0}, o.samples_per_insert);
  f(OptionInfo{"min_replay_size", nullptr, nullptr, 1}, o.min_replay_size);
  f(OptionInfo{"error_buffer", nullptr, nullptr, 0}, o.error_buffer);
  f(OptionInfo{"actor_threads", "--actors", "Actor threads (desac train)", 0, 256}, o.actor_threads);
  f(OptionInfo{"envs_per_actor", "--envs", "Environments per actor thread (desac train)", 1, 65536}, o.envs_per_actor);
  f(OptionInfo{"push_every", "--push-every", "Publish the policy to the actors every P updates", 1, 1e9}, o.push_every);
  f(OptionInfo{"log_every", nullptr, nullptr, 1}, o.log_every);
  f(OptionInfo{"checkpoint_every", "--checkpoint-every", "Write checkpoint.pt every C updates (default: the preset's)",
               1, 1e9},
    o.checkpoint_every);
  f(OptionInfo{"keep_checkpoints", "--keep-checkpoints",
               "Keep every checkpoint as checkpoints/update-NNNNNNNNN.pt beside checkpoint.pt"},
    o.keep_checkpoints);
  f(OptionInfo{"max_skipped_in_a_row", nullptr, nullptr, 1}, o.max_skipped_in_a_row);
  f(OptionInfo{"eval_episodes", "--eval-episodes", "Episodes of the final evaluation", 0, 1e8}, o.eval_episodes);
  f(OptionInfo{"eval_threads", nullptr, nullptr, 0, 1024}, o.eval_threads);
  f(OptionInfo{"eval_every", "--eval-every", "Periodic evaluation every E updates, 0 = none (default: the preset's)", 0,
               1e9},
    o.eval_every);
  f(OptionInfo{"eval_episodes_periodic", nullptr, nullptr, 1, 1e6}, o.eval_episodes_periodic);
  f(OptionInfo{"eval_wait_seconds", nullptr, nullptr, 1, 86400}, o.eval_wait_seconds);
  env::ForEachEnvOption(o.env.radar, f);
}

// Flags of `desac train` that `desac learner`, whose actors are other processes, has not.
inline bool IsEmbeddedOnly(const common::OptionInfo& info) {
  return std::string_view(info.key) == "actor_threads" || std::string_view(info.key) == "envs_per_actor";
}

// What a transition of an environment with these bounds may hold: the bounds
// widened by 0.1% and 1e-6 (float rounding), for the replay's inserts and the
// learner's batches.
replay::TransitionBounds TransitionBoundsFor(const env::OutputBounds& bounds);

// The preset names, in the order --help lists them.
const std::vector<std::string>& PresetNames();
// The radar's: "paper" (Table 2 and the paper's curriculum, ~1M updates),
// "fast" or "fast-paper-lr" (see docs/RESULTS.md for why); Pendulum-v1's:
// "pendulum" (docs/ENVIRONMENTS.md); any other environment's: "sb3"
// (Stable-Baselines3's SAC defaults, sized and named for its environment by
// PresetOptionsFor). InvalidArgument for another name.
absl::StatusOr<TrainOptions> PresetOptions(std::string_view name);
// The preset a run of `env` gets when none is named: "fast" for the radar,
// "sb3" for one from a spec file, the environment's own otherwise.
// InvalidArgument for an unknown name.
absl::StatusOr<std::string> DefaultPreset(const env::EnvOptions& env);
// The options of `preset` (env's default when empty) for a run of `env`.
// InvalidArgument for an unknown environment ("--env: ..."), an unknown
// preset, or one of another environment ("preset P trains env E, not F (its
// preset: Q)").
absl::StatusOr<TrainOptions> PresetOptionsFor(std::string_view preset, const env::EnvOptions& env);

// The environment's fields of the train options (env and, for the radar,
// time_limit, max_turn, observe_radar_distance; for one from a spec file,
// env_spec): what tells two trained environments apart.
nlohmann::json EnvJson(const env::EnvOptions& options);

void to_json(nlohmann::json& j, const TrainOptions& o);
// Overrides the fields present in `j` (a --config file or a checkpoint); unknown
// keys are an error.
absl::Status FromJson(const nlohmann::json& j, TrainOptions* o);

}  // namespace desac::job
