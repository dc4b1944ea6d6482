// Network weights as plain named arrays: how the learner hands a policy to
// actors (in-process or over gRPC) without torch types crossing components.
#pragma once

#include <cmath>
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

// "weights: tensor NAME holds a non-finite value (V at index I)", or "" when
// every value is finite: whoever receives weights refuses such a tensor.
inline std::string FirstNonFinite(const NamedTensor& t) {
  for (size_t i = 0; i < t.values.size(); ++i) {
    if (!std::isfinite(t.values[i])) {
      return "weights: tensor " + t.name + " holds a non-finite value (" + std::to_string(t.values[i]) + " at index " +
             std::to_string(i) + ")";
    }
  }
  return "";
}

}  // namespace desac::model
