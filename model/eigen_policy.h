// The actor's policy network, s -> H -> ... -> H -> (mu, log_std) with ReLU,
// in Eigen: the forward pass an actor needs, filled from the learner's
// WeightsSnapshot (the same names and shapes as model::Actor), without
// LibTorch. Not thread-safe (scratch buffers); copy one per thread.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "model/model_options.h"
#include "model/weights.h"

namespace desac::model {

class EigenPolicy {
 public:
  // InvalidArgument naming the tensor whose name or shape is not the
  // actor's of `options` (observation, action, hidden sizes and layers).
  static absl::StatusOr<EigenPolicy> FromWeights(const NetworkOptions& options, const WeightsSnapshot& weights);

  int64_t version() const { return version_; }

  // mu [n, A] and log_std [n, A] clamped to [-20, 2], for observations
  // [n, O]; all row-major.
  void Forward(const float* observations, int64_t n, float* mu, float* log_std);
  // tanh(mu): the deterministic action.
  void ActDeterministic(const float* observations, int64_t n, float* actions);
  // tanh(mu + exp(log_std) * noise), noise [n, A] standard normal: a sample.
  void ActWithNoise(const float* observations, const float* noise, int64_t n, float* actions);

 private:
  using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  struct Layer {
    Matrix weight;  // [out, in]
    Eigen::RowVectorXf bias;
  };

  std::vector<Layer> trunk_;
  Layer head_;  // [2A, H]: mu, then log_std
  int action_size_ = 0, observation_size_ = 0;
  int64_t version_ = 0;
  Matrix hidden_, out_;         // scratch
  std::vector<float> log_std_;  // scratch of the Act* calls
};

}  // namespace desac::model
