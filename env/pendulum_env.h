// Pendulum-v1 as Gymnasium documents it, K at a time (a BatchEnv): swing a
// pendulum up and hold it. The one action, in [-1, 1], is the torque as a
// share of max_torque (the environment maps it: torque = action x 2).
//
// Per step, with u = clip(action, -1, 1) * max_torque:
//   cost = angle_normalize(theta)^2 + 0.1 thetadot^2 + 0.001 u^2, reward = -cost
//   thetadot = clip(thetadot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) dt, -max_speed, max_speed)
//   theta += thetadot dt
// observation (cos theta, sin theta, thetadot). An episode starts at
// theta ~ U[-pi, pi), thetadot ~ U[-1, 1) (two draws of the environment's own
// generator, in that order) and is truncated after time_limit steps; it never
// terminates. State is kept in double, observations and rewards are float.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/env_spec.h"
#include "common/random.h"
#include "env/batch_env.h"

namespace desac::env {

inline constexpr int kPendulumObservationSize = 3;
EnvSpec PendulumSpec();

struct PendulumOptions {
  double gravity = 10.0, mass = 1.0, length = 1.0, dt = 0.05;
  double max_speed = 8.0, max_torque = 2.0;
  int32_t time_limit = 200;

  absl::Status Validate() const;
};

// Rewards in [-(pi^2 + 0.1 max_speed^2 + 0.001 max_torque^2), 0], returns that
// times time_limit, observations within max(1, max_speed).
OutputBounds OutputBoundsOf(const PendulumOptions& options);

class PendulumVecEnv final : public BatchEnv {
 public:
  // Environment i is seeded EnvSeed(run_seed, actor_id, first_env_index + i).
  // InvalidArgument for bad options or num_envs < 1.
  static absl::StatusOr<PendulumVecEnv> Create(const PendulumOptions& options, int64_t num_envs, uint64_t run_seed,
                                               uint64_t actor_id = 0, uint64_t first_env_index = 0);

  void Step(const float* actions) override;
  // Environment i restarts as environment 0 of a run seeded seed + i would.
  absl::Status Reset(uint64_t seed) override;
  // The pendulum takes no parameters: any is refused.
  absl::Status CheckParameters(const EnvParameters& parameters) const override;
  absl::Status SetParameters(const EnvParameters& parameters) override;

  const EnvSpec& spec() const override;
  int64_t size() const override { return static_cast<int64_t>(theta_.size()); }
  const float* observations() const override { return observations_.data(); }
  const float* rewards() const override { return rewards_.data(); }
  const Outcome* outcomes() const override { return outcomes_.data(); }
  const uint8_t* terminated() const override { return terminated_.data(); }
  const float* final_observations() const override { return final_observations_.data(); }
  const double* final_returns() const override { return final_returns_.data(); }
  const int32_t* final_lengths() const override { return final_lengths_.data(); }

 private:
  PendulumVecEnv(const PendulumOptions& options, int64_t num_envs, uint64_t run_seed, uint64_t actor_id,
                 uint64_t first_env_index);
  void ResetOne(int64_t i);
  void Observe(int64_t i, float* out) const;

  PendulumOptions options_;
  std::vector<double> theta_, thetadot_, returns_;
  std::vector<int32_t> t_;
  std::vector<common::Random> rng_;  // one per environment: scalar steps need no lanes
  std::vector<float> observations_, final_observations_, rewards_;
  std::vector<Outcome> outcomes_;
  std::vector<uint8_t> terminated_;
  std::vector<double> final_returns_;
  std::vector<int32_t> final_lengths_;
};

}  // namespace desac::env
