// Turns SIGINT and SIGTERM into a callback on a dedicated thread, so no work
// happens in a signal handler; a second signal ends the process at once with
// 128 + its number. Construct it before starting other threads: they inherit
// the blocked signal mask.
#pragma once

#include <pthread.h>

#include <atomic>
#include <functional>
#include <thread>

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

}  // namespace desac::cli
