// Where a learner's batches come from: the in-process replay buffer, or a
// replay server over gRPC (rpc::RemoteSampler). The training loop is the same
// for both.
#pragma once

#include <chrono>
#include <cstdint>

#include "absl/status/status.h"
#include "replay/transitions.h"

namespace desac::replay {

using Clock = std::chrono::steady_clock;
// A deadline that never passes: wait until the call can proceed or the source closes.
inline constexpr Clock::time_point kNoDeadline = Clock::time_point::max();

// A replay buffer's counters and rate-limiter state.
struct ReplayInfo {
  int64_t size = 0, capacity = 0;
  int64_t inserted = 0, sampled = 0;  // items, since creation
  int64_t rejected_chunks = 0;        // refused by validation
  double limiter_diff = 0, limiter_min_diff = 0, limiter_max_diff = 0;
  int64_t blocked_inserts = 0, blocked_samples = 0;  // callers waiting now
  bool closed = false;
};

// Implementations say whether they are thread-safe; both here are.
class BatchSource {
 public:
  virtual ~BatchSource() = default;

  // Replaces *out with n transitions. DeadlineExceeded: nothing yet, try
  // again; Cancelled: closed; any other error ends the caller's run.
  virtual absl::Status Sample(int64_t n, Transitions* out, Clock::time_point deadline) = 0;
  // Wakes every waiter; later Sample calls return Cancelled. Idempotent.
  virtual void Close() = 0;
  // The buffer's state (for a remote one, as last seen).
  virtual ReplayInfo Info() const = 0;
};

}  // namespace desac::replay
