// Transitions as contiguous arrays: what actors produce, the replay buffer
// stores and the learner trains on. No torch, no protobuf.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "absl/status/status.h"
#include "common/env_spec.h"

namespace desac::replay {

// n transitions of one environment, field by field: observations
// [n, observation_size], actions [n, action_size], rewards [n], next
// observations [n, observation_size], terminated [n] (0 or 1; a timeout is not
// terminated) and the weights version that chose each action [n].
struct Transitions {
  int observation_size = 0;
  int action_size = 0;
  std::vector<float> observations;
  std::vector<float> actions;
  std::vector<float> rewards;
  std::vector<float> next_observations;
  std::vector<uint8_t> terminated;
  std::vector<int64_t> versions;

  Transitions() = default;
  // Empty, with the spec's sizes.
  explicit Transitions(const EnvSpec& spec) : observation_size(spec.observation_size), action_size(spec.action_size) {}

  int64_t size() const { return static_cast<int64_t>(rewards.size()); }
  void Resize(int64_t n);
  void Clear() { Resize(0); }
  // Transitions [begin, size()), copied.
  Transitions Tail(int64_t begin) const;
  // Overwrites transition `row` with transition i of `other` (same sizes).
  void Set(int64_t row, const Transitions& other, int64_t i);
  // Appends transition i of `other`, which has this one's sizes.
  void Append(const Transitions& other, int64_t i);
  // Appends one transition: observation_size values at `observation` and
  // `next_observation`, action_size at `action`.
  void Append(const float* observation, const float* action, float reward, const float* next_observation,
              bool terminated, int64_t version);
};

// The values an environment can produce, as its spec gives them (the validator
// admits a margin for rounding); the defaults admit any finite value.
struct TransitionBounds {
  float min_reward = -std::numeric_limits<float>::max(), max_reward = std::numeric_limits<float>::max();
  float max_abs_observation = std::numeric_limits<float>::max();
};

// `bound` as a float: beyond float's range, the infinity of its sign (a plain
// conversion of such a double is undefined).
inline float FloatBound(double bound) {
  if (bound > std::numeric_limits<float>::max()) return std::numeric_limits<float>::infinity();
  if (bound < -std::numeric_limits<float>::max()) return -std::numeric_limits<float>::infinity();
  return static_cast<float>(bound);
}

// The largest weights version a transition may carry: 2^53, far above any
// run's and exact in a double, so a forged one cannot wrap the learner's.
inline constexpr int64_t kMaxWeightsVersion = int64_t{1} << 53;

// OK, or InvalidArgument saying which transition is wrong and how: sizes
// outside [1, kMaxSpaceSize], field sizes that disagree, a NaN or Inf, a reward or observation outside `bounds`, an
// action outside [-1, 1], a terminated flag other than 0/1, or a version outside [0, kMaxWeightsVersion].
absl::Status ValidateTransitions(const Transitions& t, const TransitionBounds& bounds = {});

}  // namespace desac::replay
