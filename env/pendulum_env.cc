#include "env/pendulum_env.h"

#include <algorithm>
#include <cmath>

#include "env/radar_env.h"
#include "fmt/format.h"

namespace desac::env {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Gymnasium's angle_normalize: into [-pi, pi).
double AngleNormalize(double x) { return std::fmod(std::fmod(x + kPi, 2 * kPi) + 2 * kPi, 2 * kPi) - kPi; }

}  // namespace

EnvSpec PendulumSpec() { return {"pendulum", kPendulumObservationSize, 1}; }

absl::Status PendulumOptions::Validate() const {
  for (const auto& [name, value] : {std::pair<const char*, double>{"gravity", gravity},
                                    {"mass", mass},
                                    {"length", length},
                                    {"dt", dt},
                                    {"max_speed", max_speed},
                                    {"max_torque", max_torque}}) {
    if (!(std::isfinite(value) && value > 0)) {
      return absl::InvalidArgumentError(
          fmt::format("PendulumOptions.{} must be a finite number > 0, got {}", name, value));
    }
  }
  if (time_limit < 1) {
    return absl::InvalidArgumentError(fmt::format("PendulumOptions.time_limit must be >= 1, got {}", time_limit));
  }
  return absl::OkStatus();
}

OutputBounds OutputBoundsOf(const PendulumOptions& o) {
  OutputBounds b;
  b.time_limit = o.time_limit;
  b.min_reward = -(kPi * kPi + 0.1 * o.max_speed * o.max_speed + 0.001 * o.max_torque * o.max_torque);
  b.min_return = b.min_reward * o.time_limit;
  b.max_abs_observation = std::max(1.0, o.max_speed);
  return b;
}

absl::StatusOr<PendulumVecEnv> PendulumVecEnv::Create(const PendulumOptions& options, int64_t num_envs,
                                                      uint64_t run_seed, uint64_t actor_id, uint64_t first_env_index) {
  if (auto s = options.Validate(); !s.ok()) return s;
  if (num_envs < 1) {
    return absl::InvalidArgumentError(fmt::format("PendulumVecEnv needs >= 1 environment, got {}", num_envs));
  }
  return PendulumVecEnv(options, num_envs, run_seed, actor_id, first_env_index);
}

PendulumVecEnv::PendulumVecEnv(const PendulumOptions& options, int64_t n, uint64_t run_seed, uint64_t actor_id,
                               uint64_t first_env_index)
    : options_(options),
      theta_(n),
      thetadot_(n),
      returns_(n),
      t_(n),
      observations_(n * kPendulumObservationSize),
      final_observations_(n * kPendulumObservationSize),
      rewards_(n),
      outcomes_(n, Outcome::kRunning),
      terminated_(n, 0),
      final_returns_(n),
      final_lengths_(n) {
  rng_.reserve(n);
  for (int64_t i = 0; i < n; ++i) {
    rng_.emplace_back(EnvSeed(run_seed, actor_id, first_env_index + i));
    ResetOne(i);
  }
}

absl::Status PendulumVecEnv::Reset(uint64_t seed) {
  for (int64_t i = 0; i < size(); ++i) {
    rng_[i] = common::Random(EnvSeed(seed + static_cast<uint64_t>(i), 0, 0));
    outcomes_[i] = Outcome::kRunning;
    ResetOne(i);
  }
  return absl::OkStatus();
}

void PendulumVecEnv::ResetOne(int64_t i) {
  theta_[i] = -kPi + 2 * kPi * rng_[i].Uniform();
  thetadot_[i] = -1.0 + 2.0 * rng_[i].Uniform();
  t_[i] = 0;
  returns_[i] = 0;
  Observe(i, &observations_[i * kPendulumObservationSize]);
}

void PendulumVecEnv::Observe(int64_t i, float* out) const {
  out[0] = static_cast<float>(std::cos(theta_[i]));
  out[1] = static_cast<float>(std::sin(theta_[i]));
  out[2] = static_cast<float>(thetadot_[i]);
}

void PendulumVecEnv::Step(const float* actions) {
  const PendulumOptions& o = options_;
  for (int64_t i = 0; i < size(); ++i) {
    const double u = std::clamp(static_cast<double>(actions[i]), -1.0, 1.0) * o.max_torque;
    const double th = theta_[i], thdot = thetadot_[i];
    const double cost = AngleNormalize(th) * AngleNormalize(th) + 0.1 * thdot * thdot + 0.001 * u * u;
    const double next_thdot = std::clamp(
        thdot + (3 * o.gravity / (2 * o.length) * std::sin(th) + 3.0 / (o.mass * o.length * o.length) * u) * o.dt,
        -o.max_speed, o.max_speed);
    theta_[i] = th + next_thdot * o.dt;
    thetadot_[i] = next_thdot;
    rewards_[i] = static_cast<float>(-cost);
    returns_[i] += -cost;
    ++t_[i];
    float* obs = &observations_[i * kPendulumObservationSize];
    Observe(i, obs);
    outcomes_[i] = t_[i] >= o.time_limit ? Outcome::kTimeout : Outcome::kRunning;
    if (outcomes_[i] == Outcome::kRunning) continue;
    std::copy(obs, obs + kPendulumObservationSize, &final_observations_[i * kPendulumObservationSize]);
    final_returns_[i] = returns_[i];
    final_lengths_[i] = t_[i];
    ResetOne(i);
  }
}

absl::Status PendulumVecEnv::CheckParameters(const EnvParameters& parameters) const {
  if (parameters.empty()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      fmt::format("the pendulum takes no parameters, got '{}'", parameters.begin()->first));
}

absl::Status PendulumVecEnv::SetParameters(const EnvParameters& parameters) { return CheckParameters(parameters); }

const EnvSpec& PendulumVecEnv::spec() const {
  static const EnvSpec spec = PendulumSpec();
  return spec;
}

}  // namespace desac::env
