// Every environment the actors can run, by name. Adding one means its
// dynamics, a BatchEnv for it and an entry here; replay, model, learner and
// actor read its EnvSpec and pass its EnvParameters through.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/env_spec.h"
#include "env/batch_env.h"
#include "env/pendulum_env.h"
#include "env/radar_env.h"

namespace desac::env {

// The radar's name. What only the radar has (the detection scale and its
// curriculum, closest approach, Figures 1-2, the turn-away fallback) is
// refused in one line for another environment.
inline constexpr std::string_view kRadar = "radar";

// An environment the service has no C++ for, described by a spec file
// (--env-spec, env/env_file.h): its sizes and what it can produce. Python
// actors step it (python/desac); the learner asks them for its evaluations.
struct ExternalEnv {
  EnvSpec spec;
  double max_abs_observation = 0;
  int32_t time_limit = 0;
  // Absent: any finite reward.
  std::optional<double> min_reward, max_reward;

  // InvalidArgument naming the first field out of range, or a name of the registry's.
  absl::Status Validate() const;
  OutputBounds Bounds() const;
  bool operator==(const ExternalEnv& o) const {
    return spec == o.spec && max_abs_observation == o.max_abs_observation && time_limit == o.time_limit &&
           min_reward == o.min_reward && max_reward == o.max_reward;
  }
};

// Which environment, and its options (one member per environment; `external`
// set exactly when it comes from a spec file, whose name `name` is then).
struct EnvOptions {
  std::string name = std::string(kRadar);
  RadarEnvOptions radar;
  PendulumOptions pendulum;
  std::optional<ExternalEnv> external;
};

std::vector<std::string> EnvNames();
// A registry environment's spec; InvalidArgument naming the known ones for an unknown name.
absl::StatusOr<EnvSpec> FindEnvSpec(std::string_view name);
// The spec of the environment `options` choose (the spec file's for an external one).
absl::StatusOr<EnvSpec> SpecOf(const EnvOptions& options);
// Whether its episodes can only be run by actors (an external environment):
// no BatchEnv of it can be made here.
bool IsExternal(const EnvOptions& options);
// OK, or InvalidArgument for an unknown name or bad options of that environment.
absl::Status ValidateEnvOptions(const EnvOptions& options);
// What that environment can produce; InvalidArgument for an unknown name.
absl::StatusOr<OutputBounds> OutputBoundsOf(const EnvOptions& options);
bool IsRadar(const EnvOptions& options);
// K environments seeded EnvSeed(run_seed, actor_id, first_env_index + i).
// InvalidArgument for an unknown name, bad options or num_envs < 1;
// FailedPrecondition for an external one.
absl::StatusOr<std::unique_ptr<BatchEnv>> MakeBatchEnv(const EnvOptions& options, int64_t num_envs, uint64_t run_seed,
                                                       uint64_t actor_id = 0, uint64_t first_env_index = 0);

}  // namespace desac::env
