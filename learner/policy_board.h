// The learner's latest policy publication: weights, curriculum stage and
// warm-up flag, as one versioned value that actors poll (in-process) or that
// the learner service streams to subscribers (distributed).
//
// Thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>

#include "model/weights.h"

namespace desac::learner {

struct PolicyPublication {
  std::shared_ptr<const model::WeightsSnapshot> weights;  // version = learner updates
  int curriculum_stage = 0;
  float detection_scale = 1.0f;
  bool random_actions = false;  // still in the warm-up
  bool done = false;            // the learner has spent its budget
  int64_t serial = 0;           // 1, 2, ... per Publish(); 0 = nothing yet
};

class PolicyBoard {
 public:
  // Replaces the publication (its serial is assigned here) and wakes waiters.
  void Publish(PolicyPublication publication);
  // The latest publication (serial 0 if none).
  PolicyPublication Latest() const;
  // Serial of the latest publication, without locking: a cheap "is there news".
  int64_t serial() const { return serial_.load(); }
  // Waits until a publication newer than have_serial exists, the deadline
  // passes or Close() is called; true and *out set in the first case.
  bool WaitNewer(int64_t have_serial, std::chrono::steady_clock::time_point deadline,
                 PolicyPublication* out) const;
  // Wakes every waiter; WaitNewer returns false from then on. Idempotent.
  void Close();
  bool closed() const;

 private:
  mutable std::mutex mu_;
  mutable std::condition_variable changed_;
  PolicyPublication latest_;  // guarded by mu_
  bool closed_ = false;       // guarded by mu_
  std::atomic<int64_t> serial_{0};
};

}  // namespace desac::learner
