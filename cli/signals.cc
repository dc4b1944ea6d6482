#include "cli/signals.h"

#include <unistd.h>

#include <csignal>

namespace desac::cli {
namespace {

// SIGUSR1 only wakes the waiter when the owner goes away.
sigset_t WaitedSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGUSR1);
  return set;
}

}  // namespace

StopOnSignal::StopOnSignal(std::function<void()> on_signal) {
  const sigset_t set = WaitedSignals();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  waiter_ = std::thread([this, set, on_signal = std::move(on_signal)] {
    while (true) {
      int received = 0;
      if (sigwait(&set, &received) != 0 || received == SIGUSR1) return;
      if (signal_.exchange(received) == 0) {
        // On its own thread, so that a second signal is heard while it runs.
        stopper_ = std::thread(on_signal);
        continue;
      }
      // A second signal: the operator will not wait for a clean stop.
      constexpr char kMessage[] = "second signal: exiting now, without a final checkpoint\n";
      (void)!write(STDERR_FILENO, kMessage, sizeof(kMessage) - 1);
      _exit(128 + received);
    }
  });
}

StopOnSignal::~StopOnSignal() {
  pthread_kill(waiter_.native_handle(), SIGUSR1);
  waiter_.join();
  if (stopper_.joinable()) stopper_.join();
}

}  // namespace desac::cli
