// K radar environments stepped together over contiguous arrays, for batched
// policy inference: observations are one [K, 5] row-major block.
//
// Environment i is the RadarEnv seeded EnvSeed(run_seed, actor_id,
// first_env_index + i), and the two agree step for step. An episode that ends is
// reset within the same Step(), so observations() is always what to act on next;
// the ended episode's last observation, return and length stay readable until
// the next Step(). Not thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "env/kernel_params.h"
#include "env/radar_env.h"

namespace desac::env {

class VecEnv {
 public:
  // InvalidArgument if `options` fail Validate() or num_envs < 1.
  static absl::StatusOr<VecEnv> Create(const RadarEnvOptions& options, int64_t num_envs,
                                       uint64_t run_seed, uint64_t actor_id = 0,
                                       uint64_t first_env_index = 0);

  // Starts an episode in every environment. Called by Create().
  void Reset();
  // Steps every environment with actions[size()] (clipped to [-1, 1], not NaN).
  void Step(const float* actions);

  // Takes effect from the next step in every environment. Must be > 0.
  void set_detection_scale(float scale);

  int64_t size() const { return static_cast<int64_t>(rewards_.size()); }
  // [K, 5]: the observations to act on (a new episode's first where one ended).
  const float* observations() const { return observations_.data(); }
  // Of the last Step(), [K] each.
  const float* rewards() const { return rewards_.data(); }
  const Outcome* outcomes() const { return outcomes_.data(); }
  const uint8_t* terminated() const { return terminated_.data(); }
  const uint8_t* truncated() const { return truncated_.data(); }
  // Row i / entry i is valid where outcomes()[i] != kRunning: the ended episode's
  // last observation [K, 5], undiscounted return and length in steps.
  const float* final_observations() const { return final_observations_.data(); }
  const double* final_returns() const { return final_returns_.data(); }
  const int32_t* final_lengths() const { return final_lengths_.data(); }
  // Number of episodes that ended in the last Step().
  int64_t episodes_ended() const { return episodes_ended_; }

 private:
  VecEnv(const RadarEnvOptions& options, int64_t num_envs, uint64_t run_seed, uint64_t actor_id,
         uint64_t first_env_index);

  RadarEnvOptions options_;
  internal::KernelParams params_;
  // Lane state.
  std::vector<float> x_, y_, heading_;
  std::vector<int32_t> t_;
  std::vector<uint32_t> rng0_, rng1_, rng2_, rng3_;
  std::vector<double> returns_;
  // Outputs.
  std::vector<float> observations_, final_observations_, rewards_;
  std::vector<Outcome> outcomes_;
  std::vector<uint8_t> terminated_, truncated_;
  std::vector<double> final_returns_;
  std::vector<int32_t> final_lengths_;
  int64_t episodes_ended_ = 0;
};

}  // namespace desac::env
