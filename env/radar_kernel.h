// The step of ENV.md over arrays of environments ("lanes"), shared by RadarEnv
// (one lane) and VecEnv (many), so both compute the same bits. Internal to desac_env.
#pragma once

#include <cstdint>

#include "env/kernel_params.h"
#include "env/radar_env.h"

namespace desac::env::internal {

// Structure-of-arrays state of n lanes; rng_* hold xoshiro128+ words.
struct Lanes {
  float* x;
  float* y;
  float* heading;
  int32_t* t;
  uint32_t* rng0;
  uint32_t* rng1;
  uint32_t* rng2;
  uint32_t* rng3;
};

// Steps lanes [0, n) once in ENV.md's order. Writes observations [n, 5]
// (row-major, after the move), rewards [n] and outcomes [n]. Lanes that end
// are not reset here.
void StepLanes(const KernelParams& params, const Lanes& lanes, const float* actions, float* observations,
               float* rewards, Outcome* outcomes, int64_t n);

// Starts an episode in lane i: position, step count, and the heading (drawn
// from the lane's generator unless fixed). Writes its observation to `observation`.
void ResetLane(const RadarEnvOptions& options, const KernelParams& params, const Lanes& lanes, int64_t i,
               float* observation);

// The observation at a position and heading.
void WriteObservation(const KernelParams& params, float x, float y, float heading, float* observation);

}  // namespace desac::env::internal
