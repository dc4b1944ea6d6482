// StopOnSignal: the first SIGTERM runs the stop callback, a second one ends
// the process at once even while the callback hangs.
#include "cli/signals.h"

#include <atomic>
#include <csignal>
#include <thread>

#include "absl/synchronization/notification.h"
#include "gtest/gtest.h"

namespace desac::cli {
namespace {

// In a forked child: a stop that never finishes, then a second signal.
void HangingStopThenSecondSignal() {
  std::atomic<bool> stopping{false};
  StopOnSignal stop([&] {
    stopping = true;
    while (true) std::this_thread::sleep_for(std::chrono::seconds(1));
  });
  kill(getpid(), SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!stopping && std::chrono::steady_clock::now() < deadline) std::this_thread::yield();
  if (!stopping) _exit(3);
  kill(getpid(), SIGTERM);
  std::this_thread::sleep_until(deadline);
  _exit(4);  // not reached when the second signal works
}

TEST(StopOnSignalDeathTest, ASecondSignalExitsAtOnceWhileTheStopHangs) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(HangingStopThenSecondSignal(), ::testing::ExitedWithCode(128 + SIGTERM), "second signal: exiting now");
}

TEST(StopOnSignal, OneSignalRunsTheCallbackOnce) {
  std::atomic<int> calls{0};
  {
    StopOnSignal stop([&] { ++calls; });
    kill(getpid(), SIGINT);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (stop.signal() == 0 && std::chrono::steady_clock::now() < deadline) std::this_thread::yield();
    EXPECT_EQ(stop.signal(), SIGINT);
  }  // joins the callback's thread
  EXPECT_EQ(calls.load(), 1);
}

// The signal's stop and main's Clear exclude each other: a Clear while a stop
// runs returns only after it, and after Clear no stop reaches the target.
TEST(StopTarget, ClearWaitsForAStopInProgressAndNoStopComesAfterIt) {
  struct Target {
    std::atomic<int> stops{0};
    absl::Notification entered, release;
  } target;
  StopTarget<Target> slot;
  slot.Set(&target);
  std::thread signal([&] {
    slot.With([](Target& t) {
      t.entered.Notify();
      t.release.WaitForNotification();
      ++t.stops;
    });
  });
  target.entered.WaitForNotification();
  std::atomic<bool> cleared{false};
  std::thread main_thread([&] {
    slot.Clear();
    cleared = true;
  });
  // A Clear that did not wait would be done well within this.
  EXPECT_FALSE(absl::Notification().WaitForNotificationWithTimeout(absl::Milliseconds(200)));
  EXPECT_FALSE(cleared.load());
  target.release.Notify();
  main_thread.join();
  signal.join();
  EXPECT_TRUE(cleared.load());
  EXPECT_EQ(target.stops.load(), 1);
  slot.With([](Target& t) { ++t.stops; });  // after Clear: nothing
  EXPECT_EQ(target.stops.load(), 1);
}

}  // namespace
}  // namespace desac::cli
