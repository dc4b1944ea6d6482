// The learner's latest policy publication (weights, curriculum stage, warm-up
// flag) as one versioned value: actor threads read it through
// BoardPolicySource, the learner service streams it to subscribers.
//
// Thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>

#include "actor/actor_loop.h"

namespace desac::job {

class PolicyBoard {
 public:
  // Replaces the publication (its serial is assigned here, and random_actions
  // cleared once EndWarmup() was called) and wakes waiters.
  void Publish(actor::Policy policy);
  // Republishes the latest policy with random_actions cleared, once: the
  // warm-up is over. Later publications keep it cleared.
  void EndWarmup();
  // The latest publication (serial 0 if none).
  actor::Policy Latest() const;
  // Serial of the latest publication, without locking: a cheap "is there news".
  int64_t serial() const { return serial_.load(); }
  // Waits until a publication newer than have_serial exists, the deadline
  // passes or Close() is called; true and *out set in the first case.
  bool WaitNewer(int64_t have_serial, std::chrono::steady_clock::time_point deadline, actor::Policy* out) const;
  // Wakes every waiter; WaitNewer returns false from then on. Idempotent.
  void Close();
  bool closed() const;

 private:
  void PublishLocked(actor::Policy policy);

  mutable std::mutex mu_;
  mutable std::condition_variable changed_;
  actor::Policy latest_;       // guarded by mu_
  bool warmup_over_ = false;   // guarded by mu_
  bool closed_ = false;        // guarded by mu_
  std::atomic<int64_t> serial_{0};
};

}  // namespace desac::job
