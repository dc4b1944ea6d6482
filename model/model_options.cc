#include "model/model_options.h"

#include "common/env_spec.h"
#include "fmt/format.h"
#include "fmt/ranges.h"

namespace desac::model {

const std::vector<AlgoInfo>& Algorithms() {
  static const std::vector<AlgoInfo> kAlgorithms = {
      {Algo::kDesac, "desac", /*quantile_critics=*/true},
      {Algo::kSac, "sac", /*quantile_critics=*/false},
  };
  return kAlgorithms;
}

std::vector<std::string> AlgoNames() {
  std::vector<std::string> names;
  for (const AlgoInfo& a : Algorithms()) names.emplace_back(a.name);
  return names;
}

const AlgoInfo& Info(Algo algo) {
  for (const AlgoInfo& a : Algorithms()) {
    if (a.algo == algo) return a;
  }
  return Algorithms().front();  // unreachable: every Algo is registered
}

std::string_view AlgoName(Algo algo) { return Info(algo).name; }

absl::StatusOr<Algo> ParseAlgo(std::string_view name) {
  for (const AlgoInfo& a : Algorithms()) {
    if (a.name == name) return a.algo;
  }
  return absl::InvalidArgumentError(
      fmt::format("unknown algo '{}': expected one of {}", name, fmt::join(AlgoNames(), ", ")));
}

absl::Status NetworkOptions::Validate() const {
  if (auto s = EnvSpec{"", observation_size, action_size}.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(fmt::format("networks: {}", std::string(s.message())));
  }
  if (critics < 1 || critics > 64) {
    return absl::InvalidArgumentError(fmt::format("critics must be in [1, 64], got {}", critics));
  }
  if (hidden < 1 || layers < 1 || embedding < 1) {
    return absl::InvalidArgumentError(
        fmt::format("hidden ({}), layers ({}) and embedding ({}) must be >= 1", hidden, layers, embedding));
  }
  return absl::OkStatus();
}

}  // namespace desac::model
