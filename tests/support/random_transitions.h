// Random but plausible transitions for tests and benchmarks: observations in
// [-1, 1], 5% target rewards, 10% terminal; and the sizes they have.
#pragma once

#include <cstdint>
#include <vector>

#include "common/env_spec.h"
#include "common/random.h"
#include "replay/transitions.h"

namespace desac::testing {

// The radar's sizes, written out: replay and rpc tests do not link env/.
inline EnvSpec TestSpec() { return {"radar", 5, 1}; }

inline replay::Transitions RandomTransitions(int64_t n, uint64_t seed, const EnvSpec& spec = TestSpec()) {
  common::Random r(seed);
  replay::Transitions t(spec);
  std::vector<float> obs(spec.observation_size), next(spec.observation_size), action(spec.action_size);
  for (int64_t i = 0; i < n; ++i) {
    for (int k = 0; k < spec.observation_size; ++k) {
      obs[k] = r.Uniform(-1, 1);
      next[k] = r.Uniform(-1, 1);
    }
    for (float& a : action) a = r.Uniform(-1, 1);
    t.Append(obs.data(), action.data(), r.Uniform() < 0.05f ? 100.0f : r.Uniform(0, 0.05f), next.data(),
             r.Uniform() < 0.1f, 0);
  }
  return t;
}

}  // namespace desac::testing
