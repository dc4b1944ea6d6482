#include "replay/transitions.h"

#include <algorithm>
#include <cmath>

#include "fmt/format.h"

namespace desac::replay {
namespace {

bool AllFinite(const float* v, int n) {
  for (int k = 0; k < n; ++k) {
    if (!std::isfinite(v[k])) return false;
  }
  return true;
}

bool WithinBound(const float* observation, float bound) {
  for (int k = 0; k < kObservationSize; ++k) {
    if (std::fabs(observation[k]) > bound) return false;
  }
  return true;
}

}  // namespace

void Transitions::Resize(int64_t n) {
  observations.resize(n * kObservationSize);
  actions.resize(n * kActionSize);
  rewards.resize(n);
  next_observations.resize(n * kObservationSize);
  terminated.resize(n);
  versions.resize(n);
}

Transitions Transitions::Tail(int64_t begin) const {
  Transitions out;
  for (int64_t i = begin; i < size(); ++i) out.Append(*this, i);
  return out;
}

void Transitions::Append(const Transitions& other, int64_t i) {
  Append(&other.observations[i * kObservationSize], other.actions[i], other.rewards[i],
         &other.next_observations[i * kObservationSize], other.terminated[i], other.versions[i]);
}

void Transitions::Append(const float* observation, float action, float reward,
                         const float* next_observation, bool is_terminated, int64_t version) {
  observations.insert(observations.end(), observation, observation + kObservationSize);
  actions.push_back(action);
  rewards.push_back(reward);
  next_observations.insert(next_observations.end(), next_observation,
                           next_observation + kObservationSize);
  terminated.push_back(is_terminated ? 1 : 0);
  versions.push_back(version);
}

absl::Status ValidateTransitions(const Transitions& t, const TransitionBounds& bounds) {
  const size_t n = t.rewards.size();
  if (t.observations.size() != n * kObservationSize || t.actions.size() != n * kActionSize ||
      t.next_observations.size() != n * kObservationSize || t.terminated.size() != n ||
      t.versions.size() != n) {
    return absl::InvalidArgumentError(fmt::format(
        "field sizes disagree: {} rewards need {} observation, {} action, {} next-observation, {} "
        "terminated and {} version values; got {}, {}, {}, {}, {}",
        n, n * kObservationSize, n * kActionSize, n * kObservationSize, n, n,
        t.observations.size(), t.actions.size(), t.next_observations.size(), t.terminated.size(),
        t.versions.size()));
  }
  for (size_t i = 0; i < n; ++i) {
    const char* problem = nullptr;
    if (!AllFinite(&t.observations[i * kObservationSize], kObservationSize)) {
      problem = "observation is not finite";
    } else if (!AllFinite(&t.next_observations[i * kObservationSize], kObservationSize)) {
      problem = "next observation is not finite";
    } else if (!std::isfinite(t.rewards[i])) {
      problem = "reward is not finite";
    } else if (t.rewards[i] < bounds.min_reward || t.rewards[i] > bounds.max_reward) {
      problem = "reward is outside what the environment can give";
    } else if (!WithinBound(&t.observations[i * kObservationSize], bounds.max_abs_observation)) {
      problem = "observation is outside what the environment can give";
    } else if (!WithinBound(&t.next_observations[i * kObservationSize], bounds.max_abs_observation)) {
      problem = "next observation is outside what the environment can give";
    } else if (!(t.actions[i] >= -1.0f && t.actions[i] <= 1.0f)) {
      problem = "action is outside [-1, 1]";
    } else if (t.terminated[i] > 1) {
      problem = "terminated is neither 0 nor 1";
    } else if (t.versions[i] < 0) {
      problem = "weights version is negative";
    }
    if (problem != nullptr) {
      return absl::InvalidArgumentError(fmt::format("transition {}: {} (action {}, reward {})", i,
                                                    problem, t.actions[i], t.rewards[i]));
    }
  }
  return absl::OkStatus();
}

}  // namespace desac::replay
