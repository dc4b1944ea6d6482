#include "env/radar_env.h"

#include <algorithm>
#include <cmath>
#include <string_view>

#include "common/random.h"
#include "env/fast_math.h"
#include "env/radar_kernel.h"
#include "fmt/format.h"

namespace desac::env {
namespace {

absl::Status RequirePositive(std::string_view name, double value) {
  if (std::isfinite(value) && value > 0.0) return absl::OkStatus();
  return absl::InvalidArgumentError(fmt::format("RadarEnvOptions.{} must be a finite number > 0, got {}", name, value));
}

absl::Status RequireFinite(std::string_view name, double value) {
  if (std::isfinite(value)) return absl::OkStatus();
  return absl::InvalidArgumentError(fmt::format("RadarEnvOptions.{} must be finite, got {}", name, value));
}

}  // namespace

absl::Status RadarEnvOptions::Validate() const {
  for (const auto& [name, value] : {std::pair<std::string_view, double>{"start_x", start_x},
                                    {"start_y", start_y},
                                    {"radar_x", radar_x},
                                    {"radar_y", radar_y},
                                    {"target_reward", target_reward}}) {
    if (auto s = RequireFinite(name, value); !s.ok()) return s;
  }
  if (start_heading) {
    if (auto s = RequireFinite("start_heading", *start_heading); !s.ok()) return s;
  }
  for (const auto& [name, value] : {std::pair<std::string_view, double>{"speed", speed},
                                    {"max_turn", max_turn},
                                    {"detection_scale", detection_scale},
                                    {"distance_reward_width", distance_reward_width},
                                    {"observation_scale", observation_scale}}) {
    if (auto s = RequirePositive(name, value); !s.ok()) return s;
  }
  if (!std::isfinite(distance_reward_scale) || distance_reward_scale < 0.0f) {
    return absl::InvalidArgumentError(
        fmt::format("RadarEnvOptions.distance_reward_scale must be finite and >= 0, got {}", distance_reward_scale));
  }
  if (max_turn >= internal::kPi) {
    return absl::InvalidArgumentError(fmt::format("RadarEnvOptions.max_turn must be below pi, got {}", max_turn));
  }
  if (time_limit < 1) {
    return absl::InvalidArgumentError(fmt::format("RadarEnvOptions.time_limit must be >= 1, got {}", time_limit));
  }
  if (start_x <= 0.0f) {
    return absl::InvalidArgumentError(
        fmt::format("RadarEnvOptions.start_x must be east of the target (> 0), got {}", start_x));
  }
  return absl::OkStatus();
}

OutputBounds OutputBoundsOf(const RadarEnvOptions& o) {
  OutputBounds b;
  b.time_limit = o.time_limit;
  b.max_reward = double(o.distance_reward_scale) + o.target_reward;
  b.max_return = double(o.distance_reward_scale) * o.time_limit + o.target_reward;
  const double reach = std::hypot(double(o.start_x), double(o.start_y)) + double(o.speed) * o.time_limit;
  // |x|, |y| <= reach; the radar distance <= reach + |radar|; sin and cos <= 1.
  b.max_abs_observation =
      std::max(1.0, (reach + std::hypot(double(o.radar_x), double(o.radar_y))) / o.observation_scale);
  return b;
}

uint64_t EnvSeed(uint64_t run_seed, uint64_t actor_id, uint64_t env_index) {
  return common::DeriveSeed({run_seed, actor_id, env_index});
}

void WriteRadarObservation(const RadarEnvOptions& options, float x, float y, float heading, float* observation) {
  internal::WriteObservation(internal::KernelParams(options), x, y, heading, observation);
}

float WrapAngle(double angle) {
  constexpr double kPiD = 3.14159265358979323846;
  double w = std::fmod(angle + kPiD, 2.0 * kPiD);
  if (w < 0.0) w += 2.0 * kPiD;
  // The float nearest pi is above pi, so a value just under pi can round onto it.
  const float wrapped = static_cast<float>(w - kPiD);
  return wrapped >= internal::kPi ? wrapped - internal::kTwoPi : wrapped;
}

float TurnAwayFromRadar(const RadarEnvOptions& o, const float* observation) {
  const double away_x = observation[0] * o.observation_scale - o.radar_x;
  const double away_y = observation[1] * o.observation_scale - o.radar_y;
  const double sin_psi = observation[2], cos_psi = observation[3];  // velocity (sin psi, cos psi)
  // Counter-clockwise angle from the velocity to the away direction; positive
  // actions turn clockwise.
  const double angle = std::atan2(sin_psi * away_y - cos_psi * away_x, sin_psi * away_x + cos_psi * away_y);
  return static_cast<float>(std::clamp(-angle / o.max_turn, -1.0, 1.0));
}

absl::StatusOr<RadarEnv> RadarEnv::Create(const RadarEnvOptions& options, uint64_t seed) {
  if (auto s = options.Validate(); !s.ok()) return s;
  return RadarEnv(options, seed);
}

RadarEnv::RadarEnv(const RadarEnvOptions& options, uint64_t seed) : options_(options), params_(options) {
  const common::Xoshiro128State s = common::SeedXoshiro128(seed);
  s0_ = s.s0;
  s1_ = s.s1;
  s2_ = s.s2;
  s3_ = s.s3;
}

Observation RadarEnv::Reset() {
  const internal::Lanes lanes{&x_, &y_, &heading_, &t_, &s0_, &s1_, &s2_, &s3_};
  Observation obs;
  internal::ResetLane(options_, params_, lanes, 0, obs.data());
  return obs;
}

StepResult RadarEnv::Step(float action) {
  const internal::Lanes lanes{&x_, &y_, &heading_, &t_, &s0_, &s1_, &s2_, &s3_};
  StepResult result;
  internal::StepLanes(params_, lanes, &action, result.observation.data(), &result.reward, &result.outcome, 1);
  return result;
}

double RadarEnv::radar_distance() const {
  return std::hypot(double(x_) - options_.radar_x, double(y_) - options_.radar_y);
}

EnvSpec RadarSpec() { return {"radar", kRadarObservationSize, kRadarActionSize}; }

void RadarEnv::set_detection_scale(float scale) {
  options_.detection_scale = scale;
  params_.set_detection_scale(scale);
}

}  // namespace desac::env
