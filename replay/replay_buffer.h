// The replay buffer: a fixed-capacity ring of transitions with uniform
// sampling, gated by a samples-per-insert rate limiter. Used in-process by
// `desac train` and wrapped by the replay server.
//
// Thread-safe: every public method may be called from any thread. Insert and
// Sample block while the rate limiter refuses, up to a deadline; Close() wakes
// them all.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>

#include "absl/status/statusor.h"
#include "common/random.h"
#include "replay/batch_source.h"
#include "replay/rate_limiter.h"
#include "replay/transitions.h"

namespace desac::replay {

struct ReplayBufferOptions {
  // Transitions kept; the oldest is overwritten first.
  int64_t capacity = 150'000;
  RateLimiterOptions limiter;
  // Seed of the sampling stream.
  uint64_t seed = 1;
  // What an inserted transition may hold (the environment's range).
  TransitionBounds bounds;

  absl::Status Validate() const;
};

class ReplayBuffer final : public BatchSource {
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
  absl::Status Sample(int64_t n, Transitions* out, Clock::time_point deadline) override;
  // Wakes every waiter; later Insert and Sample calls return Cancelled. Idempotent.
  void Close() override;

  ReplayInfo Info() const override;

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
  std::deque<int64_t> insert_queue_;  // tickets of the Insert calls, in arrival order
  int64_t next_ticket_ = 0;
  bool closed_ = false;
};

}  // namespace desac::replay
