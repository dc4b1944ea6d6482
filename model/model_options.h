// The shape of the networks (ALGORITHM.md "Networks"): what a checkpoint needs
// to rebuild them. Defaults are ALGORITHM.md's.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace desac::model {

enum class Algo { kSac, kDesac };

// The algorithm registry: every list of algorithms (flags, checkpoints,
// plots, the learner's critic ensemble) reads this one.
struct AlgoInfo {
  Algo algo;
  std::string_view name;
  bool quantile_critics;  // IQN critics with u_e / u_a; otherwise scalar Q critics
};
const std::vector<AlgoInfo>& Algorithms();
std::vector<std::string> AlgoNames();
const AlgoInfo& Info(Algo algo);

std::string_view AlgoName(Algo algo);
// A registered name; InvalidArgument otherwise.
absl::StatusOr<Algo> ParseAlgo(std::string_view name);

struct NetworkOptions {
  Algo algo = Algo::kDesac;
  // The environment's sizes (its EnvSpec): the actor's input and output, the
  // critics' input. Set by whoever knows the environment; 0 fails Validate().
  int observation_size = 0;
  int action_size = 0;
  // Critics in the ensemble, N.
  int critics = 2;
  // Hidden width H and hidden layers of every MLP. A critic costs B*K rows
  // through H x H layers, so its cost grows with H^2.
  int hidden = 64;
  int layers = 2;
  // Cosine embedding size E of the quantile critic (DESAC only).
  int embedding = 64;

  absl::Status Validate() const;
};

}  // namespace desac::model
