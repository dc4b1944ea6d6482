// A steady-clock deadline as absl::Time, for absl::Mutex waits; the maximum
// time point (replay::kNoDeadline and the like) means no deadline.
#pragma once

#include <chrono>

#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace desac::common {

inline absl::Time AbslDeadline(std::chrono::steady_clock::time_point deadline) {
  if (deadline == std::chrono::steady_clock::time_point::max()) return absl::InfiniteFuture();
  return absl::Now() + absl::FromChrono(deadline - std::chrono::steady_clock::now());
}

}  // namespace desac::common
