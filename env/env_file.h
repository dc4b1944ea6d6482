// The spec file of an environment the service has no C++ for (--env-spec
// FILE on `desac replay` and `desac learner`), a JSON object:
//
//   {"name": "my-pendulum", "observation_size": 3, "action_size": 1,
//    "max_abs_observation": 8, "time_limit": 200,
//    "min_reward": -16.3, "max_reward": 0}
//
// the reward bounds optional (absent: any finite reward). The same object is
// the "env_spec" of a run's config.json, so a resumed run needs no file.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "env/registry.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::env {

nlohmann::json ExternalEnvToJson(const ExternalEnv& env);
// InvalidArgument naming the missing, mistyped or unknown key, or the field
// out of range (ExternalEnv::Validate).
absl::StatusOr<ExternalEnv> ExternalEnvFromJson(const nlohmann::json& j);
// The options of the file's environment; InvalidArgument naming the file
// for one that cannot be read or parsed, or is not a valid spec.
absl::StatusOr<EnvOptions> ReadEnvSpecFile(const std::string& path);

}  // namespace desac::env
