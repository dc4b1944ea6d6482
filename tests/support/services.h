// The distributed service's processes in tests: free ports, run folders,
// the address a server prints, `desac status`, and a learner small enough to
// run beside the tests. Needs DESAC_BINARY (the desac executable's path).
#pragma once

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>

#include "fmt/format.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/support/child_process.h"
#include "tests/support/read_file.h"

namespace desac::testing {

// A port nothing listens on now (bound to 0, then released), for a server
// that must start after its clients.
inline int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t size = sizeof(a);
  EXPECT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), size), 0);
  EXPECT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size), 0);
  close(fd);
  return ntohs(a.sin_port);
}

inline std::string Dir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "integration_" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// "127.0.0.1:PORT" from a server's "listening on 127.0.0.1:PORT" line.
inline std::string ListeningAddress(const std::string& log) {
  std::string address;
  EXPECT_TRUE(WaitUntil(
      [&] {
        std::smatch m;
        const std::string text = ReadFile(log);
        if (!std::regex_search(text, m, std::regex("listening on (127\\.0\\.0\\.1:[0-9]+)"))) return false;
        address = m[1];
        return true;
      },
      std::chrono::seconds(30)))
      << ReadFile(log);
  return address;
}

// What `desac status <args>` printed on stdout (empty if it failed).
inline std::string StatusOutput(const std::string& args) {
  const std::string command = fmt::format("{} status {} --timeout-ms 5000 2>/dev/null", DESAC_BINARY, args);
  FILE* pipe = popen(command.c_str(), "r");
  std::string out;
  char buffer[4096];
  for (size_t n; (n = fread(buffer, 1, sizeof(buffer), pipe)) > 0;) out.append(buffer, n);
  return pclose(pipe) == 0 ? out : std::string();
}

// The learner's status as `desac status --json` prints it (null if it failed).
inline nlohmann::json Status(const std::string& learner) {
  const std::string out = StatusOutput(fmt::format("--learner {} --json", learner));
  return out.empty() ? nlohmann::json(nullptr) : nlohmann::json::parse(out, nullptr, false);
}

// The largest "weights version N" an actor has logged.
inline int64_t LoggedVersion(const std::string& log) {
  const std::string text = ReadFile(log);
  std::regex re("weights version ([0-9]+)");
  int64_t best = -1;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator(); ++it) {
    best = std::max<int64_t>(best, std::stoll((*it)[1]));
  }
  return best;
}

// PORT from a process's "metrics on http://127.0.0.1:PORT/metrics" line.
inline int MetricsPort(const std::string& log) {
  int port = 0;
  EXPECT_TRUE(WaitUntil(
      [&] {
        std::smatch m;
        const std::string text = ReadFile(log);
        if (!std::regex_search(text, m, std::regex("metrics on http://127\\.0\\.0\\.1:([0-9]+)/metrics"))) return false;
        port = std::stoi(m[1]);
        return true;
      },
      std::chrono::seconds(30)))
      << ReadFile(log);
  return port;
}

// A learner small enough to run beside the tests: a tiny DESAC, short warm-up,
// a three-stage curriculum within the first 200 updates.
inline std::string TinyConfig(const std::string& dir, int64_t updates = 100000000,
                              const std::string& curriculum = "1@0,4@60,9@120") {
  const std::string path = dir + "/config.json";
  std::ofstream(path) << R"({"updates": )" << updates << R"(, "warmup_steps": 256, "log_every": 50, "push_every": 20,
      "curriculum": ")"
                      << curriculum << R"(",
      "learner": {"batch_size": 32, "quantiles": 8, "target_quantiles": 8, "hidden": 16, "workers": 1}})";
  return path;
}

}  // namespace desac::testing
