// How many env steps an actor may report: no more than it could have taken
// since its previous report. Each actor id has a bucket that refills at
// kStepsPerSecond up to kBurst (a first report, or one after an outage of up
// to a minute at that rate); a report beyond what its bucket holds is refused
// and takes nothing from it. Far above what an actor does (tens of thousands
// of steps per second), far below what would wrap the learner's counter.
// Thread-compatible: the caller locks.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "fmt/format.h"

namespace desac::rpc {

class StepBudget {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr double kStepsPerSecond = 10e6;
  static constexpr double kBurst = 60 * kStepsPerSecond;
  // Buckets kept; beyond it the fullest (idlest) are forgotten first, which
  // gives them no more than a full bucket, what a new actor gets anyway.
  static constexpr size_t kMaxActors = 4096;

  // OK and charged, or InvalidArgument saying what the actor may report.
  absl::Status Charge(int64_t actor_id, int64_t env_steps, Clock::time_point now) {
    auto [it, fresh] = buckets_.try_emplace(actor_id, Bucket{kBurst, now});
    Bucket& b = it->second;
    if (!fresh) {
      b.steps = std::min(kBurst, b.steps + kStepsPerSecond * std::chrono::duration<double>(now - b.at).count());
      b.at = now;
    }
    if (static_cast<double>(env_steps) > b.steps) {
      return absl::InvalidArgumentError(fmt::format(
          "env_steps {} is more than actor {} can have taken since its last report (at most {:.0f}: {:.0f} per "
          "second, {:.0f} at once)",
          env_steps, actor_id, b.steps, kStepsPerSecond, kBurst));
    }
    b.steps -= static_cast<double>(env_steps);
    if (buckets_.size() > kMaxActors) ForgetIdlest();
    return absl::OkStatus();
  }

 private:
  struct Bucket {
    double steps;
    Clock::time_point at;
  };
  void ForgetIdlest() {
    auto idlest = buckets_.begin();
    for (auto it = buckets_.begin(); it != buckets_.end(); ++it) {
      if (it->second.at < idlest->second.at) idlest = it;
    }
    buckets_.erase(idlest);
  }

  absl::flat_hash_map<int64_t, Bucket> buckets_;
};

}  // namespace desac::rpc
