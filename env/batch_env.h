// K environments of one kind stepped together over contiguous arrays: what an
// actor drives, with one batched policy pass per step. The registry
// (env/registry.h) makes them by name; VecEnv is the radar's.
//
// An episode that ends is reset within the same Step(), so observations() is
// always what to act on next; the ended episode's last observation, return and
// length stay readable until the next Step(). Not thread-safe.
#pragma once

#include <cstdint>

#include "absl/status/status.h"
#include "common/env_spec.h"
#include "env/radar_env.h"
#include "fmt/format.h"

namespace desac::env {

class BatchEnv {
 public:
  virtual ~BatchEnv() = default;

  virtual const EnvSpec& spec() const = 0;
  // K.
  virtual int64_t size() const = 0;
  // Steps every environment with actions [K, action_size], each in [-1, 1]
  // (clipped) and not NaN.
  virtual void Step(const float* actions) = 0;
  // OK, or InvalidArgument naming an unknown parameter or a value out of its range.
  virtual absl::Status CheckParameters(const EnvParameters& parameters) const = 0;
  // Takes effect from the next step; CheckParameters' error changes nothing.
  virtual absl::Status SetParameters(const EnvParameters& parameters) = 0;
  // Starts a new episode in every environment, environment i's from `seed`
  // + i where the environment takes seeds so (Gymnasium's vector envs do);
  // returns are counted from here. Unimplemented where it cannot be done;
  // another error (an environment in Python that raised) is also status().
  virtual absl::Status Reset(uint64_t seed) {
    (void)seed;
    return absl::UnimplementedError(fmt::format("environment {} cannot be reset with a seed", spec().name));
  }
  // OK, or why the last Step() failed (an environment in Python that raised):
  // its outputs are then meaningless and it cannot go on.
  virtual absl::Status status() const { return absl::OkStatus(); }

  // [K, observation_size]: the observations to act on.
  virtual const float* observations() const = 0;
  // Of the last Step(), [K] each.
  virtual const float* rewards() const = 0;
  virtual const Outcome* outcomes() const = 0;
  virtual const uint8_t* terminated() const = 0;
  // Row i / entry i is valid where outcomes()[i] != kRunning: the ended
  // episode's last observation, undiscounted return and length in steps.
  virtual const float* final_observations() const = 0;
  virtual const double* final_returns() const = 0;
  virtual const int32_t* final_lengths() const = 0;
};

}  // namespace desac::env
