// The replay buffer: a fixed-capacity ring of transitions with uniform
// sampling, gated by a samples-per-insert rate limiter. Used in-process by
// `desac train` and wrapped by the replay server.
//
// Thread-safe: every public method may be called from any thread. Insert and
// Sample block while the rate limiter refuses, up to a deadline; Close() wakes
// them all.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>

#include "absl/status/statusor.h"
#include "common/random.h"
#include "replay/rate_limiter.h"
#include "replay/transitions.h"

namespace desac::replay {

using Clock = std::chrono::steady_clock;

struct ReplayBufferOptions {
  // Transitions kept; the oldest is overwritten first.
  int64_t capacity = 150'000;
  RateLimiterOptions limiter;
  // Seed of the sampling stream.
  uint64_t seed = 1;

  absl::Status Validate() const;
};

struct ReplayInfo {
  int64_t size = 0, capacity = 0;
  int64_t inserted = 0, sampled = 0;  // items, since creation
  int64_t rejected_chunks = 0;        // refused by validation
  double limiter_diff = 0, limiter_min_diff = 0, limiter_max_diff = 0;
  int64_t blocked_inserts = 0, blocked_samples = 0;  // callers waiting now
  bool closed = false;
};

class ReplayBuffer {
 public:
  // InvalidArgument if `options` fail Validate().
  static absl::StatusOr<std::unique_ptr<ReplayBuffer>> Create(const ReplayBufferOptions& options);

  // Inserts the chunk in order, each transition once the limiter allows it.
  // InvalidArgument (nothing inserted) if ValidateTransitions fails;
  // DeadlineExceeded or Cancelled (Close) leave the first *inserted in.
  absl::Status Insert(const Transitions& chunk, Clock::time_point deadline,
                      int64_t* inserted = nullptr);
  // Replaces *out with n transitions drawn uniformly with replacement, once the
  // limiter allows it. DeadlineExceeded or Cancelled (Close) leave *out unchanged.
  absl::Status Sample(int64_t n, Transitions* out, Clock::time_point deadline);
  // Wakes every waiter; later Insert and Sample calls return Cancelled. Idempotent.
  void Close();

  ReplayInfo Info() const;

 private:
  explicit ReplayBuffer(const ReplayBufferOptions& options);

  const ReplayBufferOptions options_;
  mutable std::mutex mu_;
  std::condition_variable can_insert_;  // signalled after samples and on Close
  std::condition_variable can_sample_;  // signalled after inserts and on Close
  // Guarded by mu_:
  Transitions storage_;  // capacity rows
  int64_t size_ = 0, next_ = 0;
  RateLimiter limiter_;
  common::Random random_;
  int64_t rejected_chunks_ = 0, blocked_inserts_ = 0, blocked_samples_ = 0;
  bool closed_ = false;
};

}  // namespace desac::replay
