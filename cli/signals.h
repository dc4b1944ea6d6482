// Turns SIGINT and SIGTERM into a callback on a dedicated thread, so no work
// happens in a signal handler; a second signal ends the process at once with
// 128 + its number. Construct it before starting other threads: they inherit
// the blocked signal mask.
#pragma once

#include <pthread.h>

#include <atomic>
#include <functional>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace desac::cli {

class StopOnSignal {
 public:
  explicit StopOnSignal(std::function<void()> on_signal);
  ~StopOnSignal();  // stops the waiting thread
  StopOnSignal(const StopOnSignal&) = delete;
  StopOnSignal& operator=(const StopOnSignal&) = delete;

  // The signal that arrived, or 0.
  int signal() const { return signal_.load(); }

 private:
  std::atomic<int> signal_{0};
  std::thread waiter_;
  std::thread stopper_;  // runs the callback; started by the waiter only
};

// What a signal stops, while it exists. Main sets it once the object runs
// and clears it before destroying it; the signal's callback reaches it under
// the same lock, so Clear waits for a stop in progress and no stop reaches a
// destroyed object (an atomic pointer can be read just before main clears it
// and used after).
template <typename T>
class StopTarget {
 public:
  void Set(T* target) {
    absl::MutexLock lock(&mu_);
    target_ = target;
  }
  void Clear() { Set(nullptr); }
  // stop(*target) if one is set.
  template <typename F>
  void With(F&& stop) {
    absl::MutexLock lock(&mu_);
    if (target_ != nullptr) stop(*target_);
  }

 private:
  absl::Mutex mu_;
  T* target_ ABSL_GUARDED_BY(mu_) = nullptr;
};

}  // namespace desac::cli
