// Random but plausible transitions for tests and benchmarks: observations in
// [-1, 1], 5% target rewards, 10% terminal.
#pragma once

#include <cstdint>

#include "common/random.h"
#include "replay/transitions.h"

namespace desac::testing {

inline replay::Transitions RandomTransitions(int64_t n, uint64_t seed) {
  common::Random r(seed);
  replay::Transitions t;
  for (int64_t i = 0; i < n; ++i) {
    float obs[kObservationSize], next[kObservationSize];
    for (int k = 0; k < kObservationSize; ++k) {
      obs[k] = r.Uniform(-1, 1);
      next[k] = r.Uniform(-1, 1);
    }
    t.Append(obs, r.Uniform(-1, 1), r.Uniform() < 0.05f ? 100.0f : r.Uniform(0, 0.05f), next,
             r.Uniform() < 0.1f, 0);
  }
  return t;
}

}  // namespace desac::testing
