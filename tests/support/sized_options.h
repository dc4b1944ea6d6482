// Learner options with the networks sized for the radar (TestSpec), as a
// training job sizes them from its environment.
#pragma once

#include "learner/learner_options.h"
#include "tests/support/random_transitions.h"

namespace desac::testing {

inline learner::LearnerOptions RadarSized() {
  learner::LearnerOptions o;
  o.network.observation_size = TestSpec().observation_size;
  o.network.action_size = TestSpec().action_size;
  return o;
}

}  // namespace desac::testing
