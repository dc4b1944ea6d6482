// StopOnSignal: the first SIGTERM runs the stop callback, a second one ends
// the process at once even while the callback hangs.
#include "cli/signals.h"

#include <csignal>
#include <thread>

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

}  // namespace
}  // namespace desac::cli
