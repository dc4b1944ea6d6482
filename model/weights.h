// Network weights as plain named arrays: how the learner hands a policy to
// actors (in-process or over gRPC) without torch types crossing components.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace desac::model {

struct NamedTensor {
  std::string name;            // the module's parameter name, e.g. "trunk.0.weight"
  std::vector<int64_t> shape;  // row-major
  std::vector<float> values;
};

struct WeightsSnapshot {
  int64_t version = 0;  // grows with every publication; 0 = untrained
  std::vector<NamedTensor> tensors;
};

}  // namespace desac::model
