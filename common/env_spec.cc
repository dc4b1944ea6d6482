#include "common/env_spec.h"

#include "fmt/format.h"

namespace desac {

absl::Status EnvSpec::Validate() const {
  if (observation_size < 1 || observation_size > kMaxSpaceSize || action_size < 1 || action_size > kMaxSpaceSize) {
    return absl::InvalidArgumentError(
        fmt::format("environment '{}': observation size {} and action size {} must be in [1, {}]", name,
                    observation_size, action_size, kMaxSpaceSize));
  }
  return absl::OkStatus();
}

absl::Status EnvSpec::CheckSameShape(const EnvSpec& other) const {
  if (observation_size == other.observation_size && action_size == other.action_size) return absl::OkStatus();
  return absl::InvalidArgumentError(
      fmt::format("environment shapes differ: '{}' has observations of {} and actions of {}, '{}' {} and {}", name,
                  observation_size, action_size, other.name, other.observation_size, other.action_size));
}

std::string EnvParametersText(const EnvParameters& parameters) {
  std::string text;
  for (const auto& [name, value] : parameters) text += fmt::format("{}{}={}", text.empty() ? "" : ", ", name, value);
  return text.empty() ? "none" : text;
}

}  // namespace desac
