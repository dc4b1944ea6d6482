// K radar environments stepped together (the radar's BatchEnv): observations
// are one [K, 5] row-major block.
//
// Environment i is the RadarEnv seeded EnvSeed(run_seed, actor_id,
// first_env_index + i), and the two agree step for step. Not thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "env/batch_env.h"
#include "env/kernel_params.h"
#include "env/radar_env.h"

namespace desac::env {

class VecEnv final : public BatchEnv {
 public:
  // InvalidArgument if `options` fail Validate() or num_envs < 1.
  static absl::StatusOr<VecEnv> Create(const RadarEnvOptions& options, int64_t num_envs, uint64_t run_seed,
                                       uint64_t actor_id = 0, uint64_t first_env_index = 0);

  // Starts an episode in every environment. Called by Create().
  void Reset();
  void Step(const float* actions) override;
  // Takes "detection_scale" (finite, > 0).
  absl::Status CheckParameters(const EnvParameters& parameters) const override;
  absl::Status SetParameters(const EnvParameters& parameters) override;

  const EnvSpec& spec() const override;
  int64_t size() const override { return static_cast<int64_t>(rewards_.size()); }
  const float* observations() const override { return observations_.data(); }
  const float* rewards() const override { return rewards_.data(); }
  const Outcome* outcomes() const override { return outcomes_.data(); }
  const uint8_t* terminated() const override { return terminated_.data(); }
  const uint8_t* truncated() const { return truncated_.data(); }
  const float* final_observations() const override { return final_observations_.data(); }
  const double* final_returns() const override { return final_returns_.data(); }
  const int32_t* final_lengths() const override { return final_lengths_.data(); }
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
