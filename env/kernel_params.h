// The environment's options in the form the step kernel uses them
// (reciprocals precomputed). Internal to desac_env.
#pragma once

#include <cstdint>

namespace desac::env {
struct RadarEnvOptions;
}

namespace desac::env::internal {

struct KernelParams {
  explicit KernelParams(const RadarEnvOptions& options);
  void set_detection_scale(float scale) { neg_inv_detection_scale = -1.0f / scale; }

  float speed, max_turn, radar_x, radar_y;
  float neg_inv_detection_scale;
  float distance_reward_scale, neg_inv_distance_width, target_reward;
  float inv_observation_scale;
  // inv_observation_scale, or 0 where the radar distance is not observed.
  float distance_observation_factor;
  int32_t time_limit;
};

}  // namespace desac::env::internal
