// The radar-avoidance environment of the paper, exactly as docs/ENV.md:
// an aircraft at constant speed turns by at most 6 degrees a step, is rewarded
// for closing on x = 0 and is detected by a radar with a Gaussian probability.
//
// RadarEnv is one environment for scalar code and hand checks; VecEnv
// (vec_env.h) steps many at once with the same kernel, so both agree bit for bit.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/env_spec.h"
#include "env/kernel_params.h"

namespace desac::env {

// The radar's observation [x / 45, y / 45, sin psi, cos psi, d / 45] and its
// one action, the turn command. Code outside env/ reads them from RadarSpec().
inline constexpr int kRadarObservationSize = 5;
inline constexpr int kRadarActionSize = 1;
EnvSpec RadarSpec();
// The one parameter the radar takes while training: sigma2 (> 0).
inline constexpr const char* kDetectionScaleParameter = "detection_scale";

using Observation = std::array<float, kRadarObservationSize>;

// Every constant of the environment, with ENV.md's defaults. Distances in
// nautical miles, angles in radians (compass: 0 = north, +pi/2 = east).
struct RadarEnvOptions {
  // Where every episode starts; the paper's "45 nmi east" of the origin.
  float start_x = 45.0f;
  float start_y = 0.0f;
  // Fixed start heading; unset draws it uniformly in [-pi, pi) from the
  // environment's own generator, as the paper does.
  std::optional<float> start_heading;
  // Distance flown per step: 600 kt at a 2 s step.
  float speed = 1.0f / 3.0f;
  // Largest heading change per step (action +-1): a standard-rate turn, 6 degrees.
  float max_turn = 0.10471975511965977f;
  // Radar centre; the paper's "(0, 20)" is (lat, lon).
  float radar_x = 20.0f;
  float radar_y = 0.0f;
  // sigma2 in p_d = exp(-|pos - radar|^2 / sigma2); the curriculum moves it 1 -> 4 -> 9.
  float detection_scale = 9.0f;
  // r = distance_reward_scale * exp(-x^2 / distance_reward_width) every step.
  float distance_reward_scale = 0.05f;
  float distance_reward_width = 100.0f;
  // Added on the step that reaches x <= 0.
  float target_reward = 100.0f;
  // Steps before an episode is truncated (not terminal: learners bootstrap).
  int32_t time_limit = 500;
  // Positions and the radar distance are divided by this in the observation.
  float observation_scale = 45.0f;
  // Whether observation[4] holds the distance to the radar; false writes 0
  // there, so the agent must infer the radar from its position alone.
  bool observe_radar_distance = true;

  // OK, or InvalidArgument naming the first field out of range.
  absl::Status Validate() const;
};

// What an environment can produce, for checking data that comes from
// elsewhere: every step's reward is in [min_reward, max_reward], an
// episode's return in [min_return, max_return] and its length in
// [1, time_limit], and every observation value within +-max_abs_observation.
// Exact bounds; callers add their margin. The radar's (ENV.md): rewards and
// returns >= 0, positions within start + speed * T of the origin.
struct OutputBounds {
  double min_reward = 0, max_reward = 0, min_return = 0, max_return = 0, max_abs_observation = 0;
  int32_t time_limit = 0;
};
OutputBounds OutputBoundsOf(const RadarEnvOptions& options);

// How a step ended the episode, if it did. Exactly one per step.
// kTerminated: a terminal state of an environment that is not the radar (one
// that users bring, whose terminations carry no name).
enum class Outcome : uint8_t { kRunning = 0, kTarget = 1, kDetected = 2, kTimeout = 3, kTerminated = 4 };

// Target and detection end the episode in a terminal state.
inline bool IsTerminal(Outcome o) {
  return o == Outcome::kTarget || o == Outcome::kDetected || o == Outcome::kTerminated;
}
// The time limit ends it without a terminal state.
inline bool IsTruncated(Outcome o) { return o == Outcome::kTimeout; }

// The seed of environment `env_index` of actor `actor_id` in a run: ENV.md's
// (run seed, actor id, env index) coordinates.
uint64_t EnvSeed(uint64_t run_seed, uint64_t actor_id, uint64_t env_index);

// The observation of an aircraft at (x, y) with `heading`, as the environment
// writes it (for maps over states the environment never visited).
void WriteRadarObservation(const RadarEnvOptions& options, float x, float y, float heading, float* observation);

// Wraps an angle to [-pi, pi).
float WrapAngle(double angle);

// The action, in [-1, 1], that turns toward flying straight away from the
// radar as fast as the turn rate allows, read from an observation's position
// and heading: the throttling fallback that leaves the radar behind.
float TurnAwayFromRadar(const RadarEnvOptions& options, const float* observation);

struct StepResult {
  Observation observation;  // after the move, also on the last step
  float reward = 0.0f;
  Outcome outcome = Outcome::kRunning;
  bool terminated() const { return IsTerminal(outcome); }
  bool truncated() const { return IsTruncated(outcome); }
  bool done() const { return outcome != Outcome::kRunning; }
};

// One environment with its own generator. Not thread-safe; cheap to copy.
class RadarEnv {
 public:
  // InvalidArgument if `options` fail Validate().
  static absl::StatusOr<RadarEnv> Create(const RadarEnvOptions& options, uint64_t seed);

  // Starts an episode (drawing the heading when it is not fixed) and returns
  // its first observation.
  Observation Reset();
  // One step of ENV.md's order. Requires Reset() before the first step and after
  // a step that ended the episode. Actions are clipped to [-1, 1] and must not be NaN.
  StepResult Step(float action);

  // Takes effect from the next step (the curriculum). Must be > 0.
  void set_detection_scale(float scale);

  float x() const { return x_; }
  float y() const { return y_; }
  float heading() const { return heading_; }
  int32_t steps() const { return t_; }
  // Distance from the aircraft to the radar, nmi.
  double radar_distance() const;
  const RadarEnvOptions& options() const { return options_; }

 private:
  RadarEnv(const RadarEnvOptions& options, uint64_t seed);

  RadarEnvOptions options_;
  internal::KernelParams params_;
  float x_ = 0.0f, y_ = 0.0f, heading_ = 0.0f;
  int32_t t_ = 0;
  uint32_t s0_, s1_, s2_, s3_;  // xoshiro128+ state
};

}  // namespace desac::env
