// What the components outside env/ know of an environment, in the manner of
// EnvPool's EnvSpec: its name, the sizes of its observation and action
// vectors, and the parameters the learner may change while it trains. Every
// action component lies in [-1, 1] (the policy squashes with tanh).
#pragma once

#include <map>
#include <string>

#include "absl/status/status.h"

namespace desac {

struct EnvSpec {
  std::string name;
  int observation_size = 0;
  int action_size = 0;

  // InvalidArgument unless both sizes are in [1, kMaxSpaceSize].
  absl::Status Validate() const;
  // InvalidArgument naming both specs unless the sizes agree.
  absl::Status CheckSameShape(const EnvSpec& other) const;
  bool operator==(const EnvSpec& o) const {
    return name == o.name && observation_size == o.observation_size && action_size == o.action_size;
  }
};

// Bounds the arrays that a spec sizes (and that peers send).
inline constexpr int kMaxSpaceSize = 4096;

// Run-time parameters of an environment, by name, that travel with each
// policy (a curriculum's stage): meaningful to the environment alone, which
// refuses names it does not know (the radar has "detection_scale").
using EnvParameters = std::map<std::string, float>;
// "name=value, ..." for logs ("none" when empty).
std::string EnvParametersText(const EnvParameters& parameters);

}  // namespace desac
