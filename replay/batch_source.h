// Where a learner's batches come from: the in-process replay buffer, or a
// replay server over gRPC (rpc::RemoteSampler). The training loop is the same
// for both.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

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
  double samples_per_insert = 0;
  int64_t min_size_to_sample = 0;
  // inserted * samples_per_insert - sampled, and the band it must stay in.
  double limiter_diff = 0, limiter_min_diff = 0, limiter_max_diff = 0;
  int64_t blocked_inserts = 0, blocked_samples = 0;  // callers waiting now
  bool closed = false;
  // The newest checkpoint written or restored (a replay server with a
  // checkpoint folder): transitions it holds, seconds since it was taken (-1: none).
  int64_t checkpoint_size = 0;
  double checkpoint_age_seconds = -1;
};

// Every ReplayInfo field once: f(name, field). The proto's ReplayInfo has
// exactly these fields under these names.
template <typename Info, typename F>
void ForEachReplayInfoField(Info& i, F&& f) {
  f("size", i.size);
  f("capacity", i.capacity);
  f("inserted", i.inserted);
  f("sampled", i.sampled);
  f("rejected_chunks", i.rejected_chunks);
  f("samples_per_insert", i.samples_per_insert);
  f("min_size_to_sample", i.min_size_to_sample);
  f("limiter_diff", i.limiter_diff);
  f("limiter_min_diff", i.limiter_min_diff);
  f("limiter_max_diff", i.limiter_max_diff);
  f("blocked_inserts", i.blocked_inserts);
  f("blocked_samples", i.blocked_samples);
  f("closed", i.closed);
  f("checkpoint_size", i.checkpoint_size);
  f("checkpoint_age_seconds", i.checkpoint_age_seconds);
}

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
  // Where batches come from, for logs: "the in-process replay", "replay HOST:PORT".
  virtual std::string Name() const { return "the in-process replay"; }
};

}  // namespace desac::replay
