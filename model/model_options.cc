#include "model/model_options.h"

#include "fmt/format.h"

namespace desac::model {

std::string_view AlgoName(Algo algo) { return algo == Algo::kSac ? "sac" : "desac"; }

absl::StatusOr<Algo> ParseAlgo(std::string_view name) {
  if (name == "sac") return Algo::kSac;
  if (name == "desac") return Algo::kDesac;
  return absl::InvalidArgumentError(fmt::format("unknown algo '{}': expected sac or desac", name));
}

absl::Status NetworkOptions::Validate() const {
  if (critics < 1 || critics > 64) {
    return absl::InvalidArgumentError(fmt::format("critics must be in [1, 64], got {}", critics));
  }
  if (hidden < 1 || layers < 1 || embedding < 1) {
    return absl::InvalidArgumentError(fmt::format(
        "hidden ({}), layers ({}) and embedding ({}) must be >= 1", hidden, layers, embedding));
  }
  return absl::OkStatus();
}

}  // namespace desac::model
