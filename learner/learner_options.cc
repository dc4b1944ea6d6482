#include "learner/learner_options.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "common/option_table.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::learner {
namespace {

int Cores() { return std::max(1u, std::thread::hardware_concurrency()); }

// Written by builds whose workers ran several torch threads each; read and ignored.
constexpr const char* kRetiredIntraOpThreads = "intra_op_threads";

}  // namespace

std::string_view IntrinsicAtName(IntrinsicAt at) { return at == IntrinsicAt::kCurrent ? "current" : "next"; }

absl::Status LearnerOptions::Validate() const {
  if (auto s = network.Validate(); !s.ok()) return s;
  absl::Status status;
  LearnerOptions copy = *this;  // the table visits mutable fields
  ForEachLearnerOption(copy, [&](const common::OptionInfo& info, auto&& field) {
    if (status.ok()) status = common::CheckOptionRange(info, field, "learner");
  });
  return status;
}

int LearnerOptions::ResolvedWorkers() const { return workers > 0 ? workers : std::min(network.critics, Cores()); }

void to_json(nlohmann::json& j, const LearnerOptions& options) {
  LearnerOptions o = options;
  j = nlohmann::json::object();
  ForEachLearnerOption(
      o, [&](const common::OptionInfo& info, auto&& field) { j[info.key] = common::OptionToJson(field); });
}

absl::Status FromJson(const nlohmann::json& j, LearnerOptions* o) {
  if (!j.is_object()) return absl::InvalidArgumentError("learner options must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key == kRetiredIntraOpThreads) continue;
    const absl::Status s =
        common::AssignJsonOption([&](auto&& f) { ForEachLearnerOption(*o, f); }, key, value, "learner");
    if (!s.ok()) return absl::InvalidArgumentError(s.message());
  }
  return o->Validate();
}

}  // namespace desac::learner
