#include "replay/transitions.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "fmt/format.h"
#include "fmt/ranges.h"

namespace desac::replay {
namespace {

bool AllFinite(const float* v, int n) {
  for (int k = 0; k < n; ++k) {
    if (!std::isfinite(v[k])) return false;
  }
  return true;
}

// The index of the first of `values` [n] whose magnitude is above `bound`, or -1.
int FirstBeyond(const float* values, int n, float bound) {
  for (int k = 0; k < n; ++k) {
    if (std::fabs(values[k]) > bound) return k;
  }
  return -1;
}

std::string BeyondBound(const char* what, float value, int index, float bound) {
  return fmt::format("{} value {} at index {} is beyond what the environment can give, {} (max_abs_observation)", what,
                     value, index, bound);
}

// `bound` moved outward by 0.1% and 1e-6: a float environment's rounding of
// a bound computed in double must not refuse its own extreme steps.
float Widened(float bound, float outward) {
  return FloatBound(bound + outward * (0.001 * std::fabs(static_cast<double>(bound)) + 1e-6));
}

bool WithinActionRange(const float* action, int n) {
  for (int k = 0; k < n; ++k) {
    if (!(action[k] >= -1.0f && action[k] <= 1.0f)) return false;
  }
  return true;
}

}  // namespace

void Transitions::Resize(int64_t n) {
  observations.resize(n * observation_size);
  actions.resize(n * action_size);
  rewards.resize(n);
  next_observations.resize(n * observation_size);
  terminated.resize(n);
  versions.resize(n);
}

Transitions Transitions::Tail(int64_t begin) const {
  Transitions out;
  out.observation_size = observation_size;
  out.action_size = action_size;
  for (int64_t i = begin; i < size(); ++i) out.Append(*this, i);
  return out;
}

void Transitions::Set(int64_t row, const Transitions& other, int64_t i) {
  std::copy_n(&other.observations[i * observation_size], observation_size, &observations[row * observation_size]);
  std::copy_n(&other.next_observations[i * observation_size], observation_size,
              &next_observations[row * observation_size]);
  std::copy_n(&other.actions[i * action_size], action_size, &actions[row * action_size]);
  rewards[row] = other.rewards[i];
  terminated[row] = other.terminated[i];
  versions[row] = other.versions[i];
}

void Transitions::Append(const Transitions& other, int64_t i) {
  Append(&other.observations[i * observation_size], &other.actions[i * action_size], other.rewards[i],
         &other.next_observations[i * observation_size], other.terminated[i], other.versions[i]);
}

void Transitions::Append(const float* observation, const float* action, float reward, const float* next_observation,
                         bool is_terminated, int64_t version) {
  observations.insert(observations.end(), observation, observation + observation_size);
  actions.insert(actions.end(), action, action + action_size);
  rewards.push_back(reward);
  next_observations.insert(next_observations.end(), next_observation, next_observation + observation_size);
  terminated.push_back(is_terminated ? 1 : 0);
  versions.push_back(version);
}

absl::Status ValidateTransitions(const Transitions& t, const TransitionBounds& bounds) {
  const int d = t.observation_size, a = t.action_size;
  if (d < 1 || d > kMaxSpaceSize || a < 1 || a > kMaxSpaceSize) {
    return absl::InvalidArgumentError(
        fmt::format("observation size {} and action size {} must be in [1, {}]", d, a, kMaxSpaceSize));
  }
  const size_t n = t.rewards.size();
  if (t.observations.size() != n * d || t.actions.size() != n * a || t.next_observations.size() != n * d ||
      t.terminated.size() != n || t.versions.size() != n) {
    return absl::InvalidArgumentError(
        fmt::format("field sizes disagree: {} rewards need {} observation, {} action, {} next-observation, {} "
                    "terminated and {} version values; got {}, {}, {}, {}, {}",
                    n, n * d, n * a, n * d, n, n, t.observations.size(), t.actions.size(), t.next_observations.size(),
                    t.terminated.size(), t.versions.size()));
  }
  const float min_reward = Widened(bounds.min_reward, -1), max_reward = Widened(bounds.max_reward, 1);
  const float max_abs_observation = Widened(bounds.max_abs_observation, 1);
  for (size_t i = 0; i < n; ++i) {
    std::string problem;
    const float* observation = &t.observations[i * d];
    const float* next_observation = &t.next_observations[i * d];
    const float* action = &t.actions[i * a];
    if (!AllFinite(observation, d)) {
      problem = "observation is not finite";
    } else if (!AllFinite(next_observation, d)) {
      problem = "next observation is not finite";
    } else if (!std::isfinite(t.rewards[i])) {
      problem = "reward is not finite";
    } else if (t.rewards[i] < min_reward || t.rewards[i] > max_reward) {
      problem = fmt::format("reward {} is outside what the environment can give, [{}, {}] (min_reward, max_reward)",
                            t.rewards[i], bounds.min_reward, bounds.max_reward);
    } else if (const int k = FirstBeyond(observation, d, max_abs_observation); k >= 0) {
      problem = BeyondBound("observation", observation[k], k, bounds.max_abs_observation);
    } else if (const int next_k = FirstBeyond(next_observation, d, max_abs_observation); next_k >= 0) {
      problem = BeyondBound("next observation", next_observation[next_k], next_k, bounds.max_abs_observation);
    } else if (!WithinActionRange(action, a)) {
      problem = "action is outside [-1, 1]";
    } else if (t.terminated[i] > 1) {
      problem = "terminated is neither 0 nor 1";
    } else if (t.versions[i] < 0) {
      problem = "weights version is negative";
    } else if (t.versions[i] > kMaxWeightsVersion) {
      problem = fmt::format("weights version {} is above 2^53", t.versions[i]);
    }
    if (!problem.empty()) {
      return absl::InvalidArgumentError(fmt::format("transition {}: {} (action [{}], reward {})", i, problem,
                                                    fmt::join(action, action + a, ", "), t.rewards[i]));
    }
  }
  return absl::OkStatus();
}

}  // namespace desac::replay
