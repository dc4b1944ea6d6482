#include "env/registry.h"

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

absl::StatusOr<const Entry*> Find(std::string_view name) {
  for (const Entry& e : Entries()) {
    if (e.name == name) return &e;
  }
  return absl::InvalidArgumentError(
      fmt::format("unknown environment '{}' (known: {})", name, absl::StrJoin(EnvNames(), ", ")));
}

}  // namespace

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

absl::Status ValidateEnvOptions(const EnvOptions& options) {
  absl::StatusOr<const Entry*> e = Find(options.name);
  if (!e.ok()) return e.status();
  return (*e)->validate(options);
}

absl::StatusOr<OutputBounds> OutputBoundsOf(const EnvOptions& options) {
  absl::StatusOr<const Entry*> e = Find(options.name);
  if (!e.ok()) return e.status();
  return (*e)->bounds(options);
}

bool IsRadar(const EnvOptions& options) { return options.name == kRadar; }

absl::StatusOr<std::unique_ptr<BatchEnv>> MakeBatchEnv(const EnvOptions& options, int64_t num_envs, uint64_t run_seed,
                                                       uint64_t actor_id, uint64_t first_env_index) {
  absl::StatusOr<const Entry*> e = Find(options.name);
  if (!e.ok()) return e.status();
  return (*e)->make(options, num_envs, run_seed, actor_id, first_env_index);
}

}  // namespace desac::env
