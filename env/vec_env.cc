#include "env/vec_env.h"

#include <algorithm>
#include <cmath>

#include "common/random.h"
#include "env/radar_kernel.h"
#include "fmt/format.h"

namespace desac::env {

absl::StatusOr<VecEnv> VecEnv::Create(const RadarEnvOptions& options, int64_t num_envs, uint64_t run_seed,
                                      uint64_t actor_id, uint64_t first_env_index) {
  if (auto s = options.Validate(); !s.ok()) return s;
  if (num_envs < 1) {
    return absl::InvalidArgumentError(fmt::format("VecEnv needs >= 1 environment, got {}", num_envs));
  }
  return VecEnv(options, num_envs, run_seed, actor_id, first_env_index);
}

VecEnv::VecEnv(const RadarEnvOptions& options, int64_t num_envs, uint64_t run_seed, uint64_t actor_id,
               uint64_t first_env_index)
    : options_(options),
      params_(options),
      x_(num_envs),
      y_(num_envs),
      heading_(num_envs),
      t_(num_envs),
      rng0_(num_envs),
      rng1_(num_envs),
      rng2_(num_envs),
      rng3_(num_envs),
      returns_(num_envs),
      observations_(num_envs * kRadarObservationSize),
      final_observations_(num_envs * kRadarObservationSize),
      rewards_(num_envs),
      outcomes_(num_envs, Outcome::kRunning),
      terminated_(num_envs),
      truncated_(num_envs),
      final_returns_(num_envs),
      final_lengths_(num_envs) {
  for (int64_t i = 0; i < num_envs; ++i) {
    const common::Xoshiro128State s = common::SeedXoshiro128(EnvSeed(run_seed, actor_id, first_env_index + i));
    rng0_[i] = s.s0;
    rng1_[i] = s.s1;
    rng2_[i] = s.s2;
    rng3_[i] = s.s3;
  }
  Reset();
}

void VecEnv::Reset() {
  const internal::Lanes lanes{x_.data(),    y_.data(),    heading_.data(), t_.data(),
                              rng0_.data(), rng1_.data(), rng2_.data(),    rng3_.data()};
  for (int64_t i = 0; i < size(); ++i) {
    internal::ResetLane(options_, params_, lanes, i, &observations_[i * kRadarObservationSize]);
  }
  std::fill(returns_.begin(), returns_.end(), 0.0);
  std::fill(outcomes_.begin(), outcomes_.end(), Outcome::kRunning);
  episodes_ended_ = 0;
}

void VecEnv::Step(const float* actions) {
  const internal::Lanes lanes{x_.data(),    y_.data(),    heading_.data(), t_.data(),
                              rng0_.data(), rng1_.data(), rng2_.data(),    rng3_.data()};
  const int64_t n = size();
  internal::StepLanes(params_, lanes, actions, observations_.data(), rewards_.data(), outcomes_.data(), n);
  int64_t ended = 0;
  for (int64_t i = 0; i < n; ++i) {
    const Outcome o = outcomes_[i];
    terminated_[i] = IsTerminal(o);
    truncated_[i] = IsTruncated(o);
    returns_[i] += rewards_[i];
    ended += o != Outcome::kRunning;
  }
  episodes_ended_ = ended;
  if (ended == 0) return;
  for (int64_t i = 0; i < n; ++i) {
    if (outcomes_[i] == Outcome::kRunning) continue;
    float* obs = &observations_[i * kRadarObservationSize];
    std::copy(obs, obs + kRadarObservationSize, &final_observations_[i * kRadarObservationSize]);
    final_returns_[i] = returns_[i];
    final_lengths_[i] = t_[i];
    returns_[i] = 0.0;
    internal::ResetLane(options_, params_, lanes, i, obs);
  }
}

const EnvSpec& VecEnv::spec() const {
  static const EnvSpec spec = RadarSpec();
  return spec;
}

absl::Status VecEnv::CheckParameters(const EnvParameters& parameters) const {
  for (const auto& [name, value] : parameters) {
    if (name != kDetectionScaleParameter) {
      return absl::InvalidArgumentError(
          fmt::format("the radar has no parameter '{}' (it takes {})", name, kDetectionScaleParameter));
    }
    if (!(value > 0.0f) || !std::isfinite(value)) {
      return absl::InvalidArgumentError(fmt::format("{} must be finite and > 0, got {}", name, value));
    }
  }
  return absl::OkStatus();
}

absl::Status VecEnv::SetParameters(const EnvParameters& parameters) {
  if (auto s = CheckParameters(parameters); !s.ok()) return s;
  if (auto it = parameters.find(kDetectionScaleParameter); it != parameters.end()) {
    options_.detection_scale = it->second;
    params_.set_detection_scale(it->second);
  }
  return absl::OkStatus();
}

}  // namespace desac::env
