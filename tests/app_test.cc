// RunApp's last line of defence: an exception that no command turned into a
// status, on the command's thread or any other, prints one line under the
// command's name and fails; nothing of the exception's later lines appears.
#include "cli/app.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace desac::cli {
namespace {

// What a LibTorch error looks like: its message, then stack frames.
constexpr char kMultiLine[] =
    "Index tensor must have the same number of dimensions\nException raised from frame 1\n"
    "frame #0: c10::Error::Error() + 0x1c";

int RunDesac(const std::vector<std::function<Subcommand(CLI::App&)>>& commands, std::vector<std::string> args) {
  args.insert(args.begin(), "desac");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return RunApp(static_cast<int>(argv.size()), argv.data(), commands);
}

Subcommand AddThrowing(CLI::App& parent) {
  CLI::App* app = parent.add_subcommand("throwing", "throws what no code caught");
  return {app, []() -> int { throw std::runtime_error(kMultiLine); }};
}

Subcommand AddThrowingOnAThread(CLI::App& parent) {
  CLI::App* app = parent.add_subcommand("threaded", "a thread throws what no code caught");
  return {app, [] {
            std::thread([] { throw std::length_error(kMultiLine); }).join();
            return 0;
          }};
}

TEST(RunApp, AnExceptionFromACommandIsItsFirstLineAndExitOne) {
  testing::internal::CaptureStderr();
  const int code = RunDesac({AddThrowing}, {"throwing"});
  EXPECT_EQ(testing::internal::GetCapturedStderr(),
            "desac throwing: error: Index tensor must have the same number of dimensions\n");
  EXPECT_EQ(code, 1);
}

TEST(RunApp, AnExceptionOnAnotherThreadIsOneLineAndExitOneWithoutACoreDump) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(RunDesac({AddThrowingOnAThread}, {"threaded"}), testing::ExitedWithCode(1),
              "^desac threaded: error: uncaught exception: Index tensor must have the same number of dimensions\n$");
}

TEST(RunApp, AWrongFlagIsOneLineAndExitTwo) {
  testing::internal::CaptureStderr();
  const int code = RunDesac({AddThrowing}, {"throwing", "--no-such-flag"});
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(code, 2);
  EXPECT_EQ(err.rfind("desac throwing: error: ", 0), 0u) << err;
  EXPECT_NE(err.find("--no-such-flag"), std::string::npos) << err;
  EXPECT_EQ(err.find('\n'), err.size() - 1) << err;
}

}  // namespace
}  // namespace desac::cli
