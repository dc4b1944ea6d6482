// The learner's latest policy publication (weights, curriculum stage, warm-up
// flag) as one versioned value: actor threads read it through
// BoardPolicySource, the learner service streams it to subscribers.
//
// Thread-safe.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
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
  // The latest of the last kHistory publications whose weights version is at
  // most `version`, else the oldest of them.
  actor::Policy LatestUpTo(int64_t version) const;
  static constexpr size_t kHistory = 8;
  // Serial of the latest publication, without locking: a cheap "is there news".
  int64_t serial() const { return serial_.load(); }
  // Marks the board closed (the learner service ends its streams). Idempotent.
  void Close();
  bool closed() const;

  // Calls `on_change` after every Publish, EndWarmup and Close, on the
  // caller's thread and never under the board's lock (it may read the
  // board), until removed. The learner service's streams wake this way.
  int64_t AddListener(std::function<void()> on_change) const;
  // Returns once no call of that listener is running.
  void RemoveListener(int64_t id) const;

 private:
  void PublishLocked(actor::Policy policy) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Notify() ABSL_LOCKS_EXCLUDED(mu_, listeners_mu_);

  // Waiters wake on every release of mu_ (absl::Mutex re-checks conditions).
  mutable absl::Mutex mu_;
  actor::Policy latest_ ABSL_GUARDED_BY(mu_);
  std::deque<actor::Policy> history_ ABSL_GUARDED_BY(mu_);  // latest_ last
  bool warmup_over_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  std::atomic<int64_t> serial_{0};
  // Held while listeners run, so RemoveListener returns only once its listener
  // is done; a listener may take mu_ and call into gRPC (whose reactions never take this).
  mutable absl::Mutex listeners_mu_;
  mutable std::map<int64_t, std::function<void()>> listeners_ ABSL_GUARDED_BY(listeners_mu_);
  mutable int64_t next_listener_ ABSL_GUARDED_BY(listeners_mu_) = 0;
};

}  // namespace desac::job
