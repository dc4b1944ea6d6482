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
      distance_observation_factor(o.observe_radar_distance ? inv_observation_scale : 0.0f),
      time_limit(o.time_limit) {}

// One clone per instruction set, picked at load time. Every clone does the same
// IEEE arithmetic (no FMA contraction; see env/CMakeLists.txt), so results do
// not depend on the machine. The step is split into passes over blocks of lanes
// because GCC vectorises each short branch-free loop but not their fusion.
__attribute__((target_clones("avx512f", "avx2", "default"))) void StepLanes(const KernelParams& p, const Lanes& lanes,
                                                                            const float* __restrict actions,
                                                                            float* __restrict observations,
                                                                            float* __restrict rewards,
                                                                            Outcome* __restrict outcomes, int64_t n) {
  constexpr int64_t kBlock = 256;
  float* __restrict xs = lanes.x;
  float* __restrict ys = lanes.y;
  float* __restrict headings = lanes.heading;
  int32_t* __restrict ts = lanes.t;
  uint32_t* __restrict r0 = lanes.rng0;
  uint32_t* __restrict r1 = lanes.rng1;
  uint32_t* __restrict r2 = lanes.rng2;
  uint32_t* __restrict r3 = lanes.rng3;
  // Written as bytes: GCC has no vector type for an enum.
  uint8_t* __restrict outcome_codes = reinterpret_cast<uint8_t*>(outcomes);
  float sines[kBlock], cosines[kBlock], radar_d2[kBlock], p_detect[kBlock];
  for (int64_t begin = 0; begin < n; begin += kBlock) {
    const int64_t m = n - begin < kBlock ? n - begin : kBlock;
    // 1. Turn: clip, then wrap to [-pi, pi) (one correction suffices for a turn
    // under pi). 2. Move.
#pragma GCC ivdep  // lanes and outputs never overlap
    for (int64_t j = 0; j < m; ++j) {
      const int64_t i = begin + j;
      float a = actions[i];
      a = a < -1.0f ? -1.0f : (a > 1.0f ? 1.0f : a);
      float heading = headings[i] + a * p.max_turn;
      heading = heading >= kPi ? heading - kTwoPi : heading;
      heading = heading < -kPi ? heading + kTwoPi : heading;
      const SinCosResult sc = SinCos(heading);
      headings[i] = heading;
      xs[i] += p.speed * sc.sin;
      ys[i] += p.speed * sc.cos;
      ts[i] += 1;
      sines[j] = sc.sin;
      cosines[j] = sc.cos;
    }
    // 3-4. Distance reward and the target; the radar's detection probability.
#pragma GCC ivdep  // lanes and outputs never overlap
    for (int64_t j = 0; j < m; ++j) {
      const int64_t i = begin + j;
      const float x = xs[i];
      const float dx = x - p.radar_x;
      const float dy = ys[i] - p.radar_y;
      radar_d2[j] = dx * dx + dy * dy;
      p_detect[j] = ExpNonPositive(radar_d2[j] * p.neg_inv_detection_scale);
      rewards[i] = p.distance_reward_scale * ExpNonPositive(x * x * p.neg_inv_distance_width) +
                   p.target_reward * static_cast<float>(x <= 0.0f);
    }
    // 5. Detection: one draw from the lane's generator, only when the target was
    // not reached. 6. Time limit. Masks and bitwise logic instead of selects and
    // &&: GCC turns selects that share a condition into branches, which do not
    // vectorise.
#pragma GCC ivdep  // lanes and outputs never overlap
    for (int64_t j = 0; j < m; ++j) {
      const int64_t i = begin + j;
      const uint32_t target = xs[i] <= 0.0f;
      const uint32_t keep = 0u - target;  // all ones where the state must not advance
      const uint32_t old0 = r0[i], old1 = r1[i], old2 = r2[i], old3 = r3[i];
      uint32_t s0 = old0, s1 = old1, s2 = old2, s3 = old3;
      const float u = common::UniformFromBits(common::Xoshiro128Next(s0, s1, s2, s3));
      r0[i] = (old0 & keep) | (s0 & ~keep);
      r1[i] = (old1 & keep) | (s1 & ~keep);
      r2[i] = (old2 & keep) | (s2 & ~keep);
      r3[i] = (old3 & keep) | (s3 & ~keep);
      const uint32_t detected = (target ^ 1u) & static_cast<uint32_t>(u < p_detect[j]);
      const uint32_t timeout = (target ^ 1u) & (detected ^ 1u) & static_cast<uint32_t>(ts[i] >= p.time_limit);
      outcome_codes[i] = static_cast<uint8_t>(target | (detected << 1) | (timeout * 3));
    }
    // The observation after the move.
#pragma GCC ivdep  // lanes and outputs never overlap
    for (int64_t j = 0; j < m; ++j) {
      const int64_t i = begin + j;
      float* obs = observations + i * kRadarObservationSize;
      obs[0] = xs[i] * p.inv_observation_scale;
      obs[1] = ys[i] * p.inv_observation_scale;
      obs[2] = sines[j];
      obs[3] = cosines[j];
      obs[4] = std::sqrt(radar_d2[j]) * p.distance_observation_factor;
    }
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
  observation[4] = std::sqrt(dx * dx + dy * dy) * p.distance_observation_factor;
}

void ResetLane(const RadarEnvOptions& options, const KernelParams& params, const Lanes& lanes, int64_t i,
               float* observation) {
  float heading;
  if (options.start_heading) {
    heading = WrapAngle(*options.start_heading);
  } else {
    const float u =
        common::UniformFromBits(common::Xoshiro128Next(lanes.rng0[i], lanes.rng1[i], lanes.rng2[i], lanes.rng3[i]));
    heading = WrapAngle(-kPi + kTwoPi * u);
  }
  lanes.x[i] = options.start_x;
  lanes.y[i] = options.start_y;
  lanes.heading[i] = heading;
  lanes.t[i] = 0;
  WriteObservation(params, options.start_x, options.start_y, heading, observation);
}

}  // namespace desac::env::internal
