#include "env/env_file.h"

#include <fstream>
#include <set>

#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::env {

nlohmann::json ExternalEnvToJson(const ExternalEnv& env) {
  nlohmann::json j = {{"name", env.spec.name},
                      {"observation_size", env.spec.observation_size},
                      {"action_size", env.spec.action_size},
                      {"max_abs_observation", env.max_abs_observation},
                      {"time_limit", env.time_limit}};
  if (env.min_reward) j["min_reward"] = *env.min_reward;
  if (env.max_reward) j["max_reward"] = *env.max_reward;
  return j;
}

absl::StatusOr<ExternalEnv> ExternalEnvFromJson(const nlohmann::json& j) {
  if (!j.is_object()) return absl::InvalidArgumentError("env spec must be a JSON object");
  static const std::set<std::string> kKeys = {"name",       "observation_size", "action_size", "max_abs_observation",
                                              "time_limit", "min_reward",       "max_reward"};
  for (const auto& [key, value] : j.items()) {
    if (!kKeys.count(key)) {
      return absl::InvalidArgumentError(
          fmt::format("env spec: unknown key '{}' (known: name, observation_size, action_size, max_abs_observation, "
                      "time_limit, min_reward, max_reward)",
                      key));
    }
  }
  const auto refuse = [&j](const char* key, const char* type) {
    if (!j.contains(key)) return absl::InvalidArgumentError(fmt::format("env spec: '{}' is missing ({})", key, type));
    return absl::InvalidArgumentError(fmt::format("env spec: '{}' must be {}, got {}", key, type, j[key].dump()));
  };
  ExternalEnv e;
  if (!j.contains("name") || !j["name"].is_string()) return refuse("name", "a string");
  e.spec.name = j["name"].get<std::string>();
  const std::pair<const char*, int*> ints[] = {{"observation_size", &e.spec.observation_size},
                                               {"action_size", &e.spec.action_size},
                                               {"time_limit", &e.time_limit}};
  for (const auto& [key, field] : ints) {
    if (!j.contains(key) || !j[key].is_number_integer() || j[key].get<int64_t>() < 0 ||
        j[key].get<int64_t>() > (int64_t{1} << 30)) {
      return refuse(key, "an integer in [0, 2^30]");
    }
    *field = j[key].get<int>();
  }
  if (!j.contains("max_abs_observation") || !j["max_abs_observation"].is_number()) {
    return refuse("max_abs_observation", "a number");
  }
  e.max_abs_observation = j["max_abs_observation"].get<double>();
  for (const auto& [key, field] : {std::pair{"min_reward", &e.min_reward}, std::pair{"max_reward", &e.max_reward}}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_number()) return refuse(key, "a number");
    *field = j[key].get<double>();
  }
  if (auto s = e.Validate(); !s.ok()) return s;
  return e;
}

absl::StatusOr<EnvOptions> ReadEnvSpecFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::InvalidArgumentError(fmt::format("env spec file '{}': cannot be read", path));
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return absl::InvalidArgumentError(fmt::format("env spec file '{}': not valid JSON", path));
  absl::StatusOr<ExternalEnv> e = ExternalEnvFromJson(j);
  if (!e.ok())
    return absl::InvalidArgumentError(fmt::format("env spec file '{}': {}", path, std::string(e.status().message())));
  EnvOptions options;
  options.name = e->spec.name;
  options.external = std::move(*e);
  return options;
}

}  // namespace desac::env
