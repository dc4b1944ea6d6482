// The `desac` binary as a user runs it: exit codes, one-line errors, JSON keys.
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <set>
#include <string>

#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/exact_detection.h"

namespace desac {
namespace {

struct Result {
  int exit_code;
  std::string out;  // stdout
  std::string err;  // stderr
};

// Runs the binary with `args` (a shell-quoted string), capturing both streams.
Result RunDesac(const std::string& args) {
  const std::string err_path = ::testing::TempDir() + "desac_cli_test_stderr.txt";
  const std::string command = std::string(DESAC_BINARY) + " " + args + " 2>" + err_path;
  FILE* pipe = popen(command.c_str(), "r");
  EXPECT_NE(pipe, nullptr);
  Result r;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) r.out.append(buffer.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (FILE* f = fopen(err_path.c_str(), "r")) {
    while ((n = fread(buffer.data(), 1, buffer.size(), f)) > 0) r.err.append(buffer.data(), n);
    fclose(f);
  }
  return r;
}

int CountLines(const std::string& s) {
  int lines = 0;
  for (char c : s) lines += c == '\n';
  return lines;
}

TEST(DesacCli, HelpWorksForTheBinaryAndTheEnvCommand) {
  for (const char* args : {"--help", "env --help"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 0) << args;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << args;
  }
}

TEST(DesacCli, EnvJsonHasExactlyTheDocumentedKeys) {
  const Result r = RunDesac("env --episodes 50 --seed 3 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  std::set<std::string> keys;
  for (const auto& [key, value] : j.items()) keys.insert(key);
  EXPECT_EQ(keys, (std::set<std::string>{"episodes", "detection_rate", "target_rate", "timeout_rate",
                                         "return_mean", "return_variance", "return_min",
                                         "return_max", "length_mean"}));
  EXPECT_EQ(j["episodes"], 50);
  EXPECT_NEAR(j["detection_rate"].get<double>() + j["target_rate"].get<double>() +
                  j["timeout_rate"].get<double>(),
              1.0, 1e-12);
}

TEST(DesacCli, IssueAcceptanceCommandMatchesTheExactDetectionProbability) {
  const Result r = RunDesac(
      "env --policy constant --action 0 --heading -76.1 --episodes 20000 --seed 1 "
      "--detection-scale 9 --threads 2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double exact =
      testing::ExactConstantFlight(-76.1 * M_PI / 180.0, 0.0, 9.0).detection_probability;
  EXPECT_NEAR(nlohmann::json::parse(r.out)["detection_rate"].get<double>(), exact,
              testing::FourSigma(exact, 20000));
}

TEST(DesacCli, WrongFlagsAndValuesGiveOneLineAndExitTwo) {
  for (const char* args :
       {"", "env --episodes 0", "env --episodes many", "env --action 3", "env --policy spiral",
        "env --detection-scale -1", "env --threads 0", "env --bogus", "nosuchcommand",
        "env --policy random --action 0.5"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 2) << "'" << args << "'";
    EXPECT_EQ(CountLines(r.err), 1) << "'" << args << "': " << r.err;
    EXPECT_NE(r.err.find("error"), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

}  // namespace
}  // namespace desac
