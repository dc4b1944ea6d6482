// Every environment the actors can run, by name. Adding one means its
// dynamics, a BatchEnv for it and an entry here; replay, model, learner and
// actor read its EnvSpec and pass its EnvParameters through.
#pragma once

#include <cstdint>
#include <memory>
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

// Which environment, and its options (one member per environment).
struct EnvOptions {
  std::string name = std::string(kRadar);
  RadarEnvOptions radar;
  PendulumOptions pendulum;
};

std::vector<std::string> EnvNames();
// InvalidArgument naming the known ones for an unknown name.
absl::StatusOr<EnvSpec> FindEnvSpec(std::string_view name);
// OK, or InvalidArgument for an unknown name or bad options of that environment.
absl::Status ValidateEnvOptions(const EnvOptions& options);
// What that environment can produce; InvalidArgument for an unknown name.
absl::StatusOr<OutputBounds> OutputBoundsOf(const EnvOptions& options);
bool IsRadar(const EnvOptions& options);
// K environments seeded EnvSeed(run_seed, actor_id, first_env_index + i).
// InvalidArgument for an unknown name, bad options or num_envs < 1.
absl::StatusOr<std::unique_ptr<BatchEnv>> MakeBatchEnv(const EnvOptions& options, int64_t num_envs, uint64_t run_seed,
                                                       uint64_t actor_id = 0, uint64_t first_env_index = 0);

}  // namespace desac::env
