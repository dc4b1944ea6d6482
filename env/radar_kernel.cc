#include "env/radar_kernel.h"

#include <cmath>

#include "common/random.h"
#include "env/fast_math.h"

namespace desac::env::internal {

KernelParams::KernelParams(const RadarEnvOptions& o)
    : speed(o.speed),
      max_turn(o.max_turn),
      radar_x(o.radar_x),
      radar_y(o.radar_y),
      neg_inv_detection_scale(-1.0f / o.detection_scale),
      distance_reward_scale(o.distance_reward_scale),
      neg_inv_distance_width(-1.0f / o.distance_reward_width),
      target_reward(o.target_reward),
      inv_observation_scale(1.0f / o.observation_scale),
      time_limit(o.time_limit) {}

// One clone per instruction set, picked at load time: the loop is the same
// IEEE arithmetic in every clone (no FMA contraction, see CMakeLists.txt), so
// results do not depend on the machine.
__attribute__((target_clones("avx512f", "avx2", "default"))) void StepLanes(
    const KernelParams& p, const Lanes& lanes, const float* __restrict actions,
    float* __restrict observations, float* __restrict rewards, Outcome* __restrict outcomes,
    int64_t n) {
  float* __restrict xs = lanes.x;
  float* __restrict ys = lanes.y;
  float* __restrict headings = lanes.heading;
  int32_t* __restrict ts = lanes.t;
  uint32_t* __restrict r0 = lanes.rng0;
  uint32_t* __restrict r1 = lanes.rng1;
  uint32_t* __restrict r2 = lanes.rng2;
  uint32_t* __restrict r3 = lanes.rng3;
  for (int64_t i = 0; i < n; ++i) {
    // 1. Turn: clip, then wrap to [-pi, pi); one correction suffices for a turn under pi.
    float a = actions[i];
    a = a < -1.0f ? -1.0f : (a > 1.0f ? 1.0f : a);
    float heading = headings[i] + a * p.max_turn;
    heading = heading >= kPi ? heading - kTwoPi : heading;
    heading = heading < -kPi ? heading + kTwoPi : heading;
    // 2. Move.
    const SinCosResult sc = SinCos(heading);
    const float x = xs[i] + p.speed * sc.sin;
    const float y = ys[i] + p.speed * sc.cos;
    const int32_t t = ts[i] + 1;
    // 3-4. Distance reward, and the target.
    const bool target = x <= 0.0f;
    const float reward = p.distance_reward_scale * ExpNonPositive(x * x * p.neg_inv_distance_width) +
                         (target ? p.target_reward : 0.0f);
    // 5. Detection: one draw from the lane's generator, only when the target was not reached.
    uint32_t s0 = r0[i], s1 = r1[i], s2 = r2[i], s3 = r3[i];
    const float u = common::UniformFromBits(common::Xoshiro128Next(s0, s1, s2, s3));
    const float dx = x - p.radar_x;
    const float dy = y - p.radar_y;
    const float d2 = dx * dx + dy * dy;
    const bool detected = !target && u < ExpNonPositive(d2 * p.neg_inv_detection_scale);
    // 6. Time limit.
    const bool timeout = !target && !detected && t >= p.time_limit;

    r0[i] = target ? r0[i] : s0;
    r1[i] = target ? r1[i] : s1;
    r2[i] = target ? r2[i] : s2;
    r3[i] = target ? r3[i] : s3;
    xs[i] = x;
    ys[i] = y;
    headings[i] = heading;
    ts[i] = t;
    rewards[i] = reward;
    outcomes[i] = static_cast<Outcome>(target ? 1 : (detected ? 2 : (timeout ? 3 : 0)));
    float* obs = observations + i * kObservationSize;
    obs[0] = x * p.inv_observation_scale;
    obs[1] = y * p.inv_observation_scale;
    obs[2] = sc.sin;
    obs[3] = sc.cos;
    obs[4] = std::sqrt(d2) * p.inv_observation_scale;
  }
}

void WriteObservation(const KernelParams& p, float x, float y, float heading, float* observation) {
  const SinCosResult sc = SinCos(heading);
  const float dx = x - p.radar_x;
  const float dy = y - p.radar_y;
  observation[0] = x * p.inv_observation_scale;
  observation[1] = y * p.inv_observation_scale;
  observation[2] = sc.sin;
  observation[3] = sc.cos;
  observation[4] = std::sqrt(dx * dx + dy * dy) * p.inv_observation_scale;
}

void ResetLane(const RadarEnvOptions& options, const KernelParams& params, const Lanes& lanes,
               int64_t i, float* observation) {
  float heading;
  if (options.start_heading) {
    heading = WrapAngle(*options.start_heading);
  } else {
    const float u = common::UniformFromBits(
        common::Xoshiro128Next(lanes.rng0[i], lanes.rng1[i], lanes.rng2[i], lanes.rng3[i]));
    heading = WrapAngle(-kPi + kTwoPi * u);
  }
  lanes.x[i] = options.start_x;
  lanes.y[i] = options.start_y;
  lanes.heading[i] = heading;
  lanes.t[i] = 0;
  WriteObservation(params, options.start_x, options.start_y, heading, observation);
}

}  // namespace desac::env::internal
