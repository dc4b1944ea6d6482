// The fault proxy the reliability tests put between processes: it forwards
// every byte once and in order, and each fault does what it says.
#include "tests/support/fault_proxy.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <random>
#include <string>
#include <thread>

#include "gtest/gtest.h"

namespace desac::testing {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

int Connect(const std::string& address) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(std::stoi(address.substr(address.rfind(':') + 1))));
  inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  EXPECT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << address;
  return fd;
}

// Echoes every connection's bytes back until its peer closes; counts them.
class EchoServer {
 public:
  EchoServer() {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    listen(fd_, 8);
    socklen_t length = sizeof a;
    getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &length);
    port_ = ntohs(a.sin_port);
    thread_ = std::thread([this] {
      while (true) {
        const int c = accept(fd_, nullptr, nullptr);
        if (c < 0) return;  // closed by the destructor
        std::thread([c] {
          char buffer[4096];
          for (ssize_t n; (n = recv(c, buffer, sizeof buffer, 0)) > 0;) {
            for (ssize_t sent = 0; sent < n;) {
              const ssize_t w = send(c, buffer + sent, static_cast<size_t>(n - sent), MSG_NOSIGNAL);
              if (w <= 0) break;
              sent += w;
            }
          }
          close(c);
        }).detach();
      }
    });
  }
  ~EchoServer() {
    shutdown(fd_, SHUT_RDWR);
    close(fd_);
    thread_.join();
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }

 private:
  int fd_ = -1, port_ = 0;
  std::thread thread_;
};

// Reads exactly n bytes (or until the deadline, the error or the end).
std::string ReadBytes(int fd, size_t n, milliseconds limit, int* error = nullptr) {
  std::string got;
  const auto deadline = Clock::now() + limit;
  char buffer[65536];
  while (got.size() < n && Clock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 20) <= 0) continue;
    const ssize_t r = recv(fd, buffer, std::min(sizeof buffer, n - got.size()), 0);
    if (r <= 0) {
      if (error != nullptr) *error = r < 0 ? errno : 0;
      break;
    }
    got.append(buffer, static_cast<size_t>(r));
  }
  return got;
}

void SendAll(int fd, const std::string& bytes) {
  for (size_t sent = 0; sent < bytes.size();) {
    const ssize_t w = send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    ASSERT_GT(w, 0);
    sent += static_cast<size_t>(w);
  }
}

std::string RandomBytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng());
  return s;
}

TEST(FaultProxy, ForwardsEveryByteOnceAndInOrderBothWays) {
  EchoServer echo;
  FaultProxy proxy(echo.address());
  const int fd = Connect(proxy.address());
  const std::string sent = RandomBytes(3 << 20, 1);
  std::thread writer([&] { SendAll(fd, sent); });
  const std::string echoed = ReadBytes(fd, sent.size(), milliseconds(30'000));
  writer.join();
  EXPECT_EQ(echoed.size(), sent.size());
  EXPECT_TRUE(echoed == sent);
  EXPECT_EQ(proxy.bytes_forwarded(), 2 * static_cast<int64_t>(sent.size()));  // there and back
  close(fd);
}

// A lower bound only: the delay is the fault's promise; what else the machine adds is not.
TEST(FaultProxy, ARoundTripTakesAtLeastTwiceTheDelayAndABandwidthCapAtLeastItsTime) {
  EchoServer echo;
  FaultProxy proxy(echo.address());
  proxy.SetDelay(milliseconds(100));
  const int fd = Connect(proxy.address());
  auto start = Clock::now();
  SendAll(fd, "ping");
  EXPECT_EQ(ReadBytes(fd, 4, milliseconds(10'000)), "ping");
  EXPECT_GE(Clock::now() - start, milliseconds(200));

  proxy.SetDelay(milliseconds(0));
  proxy.SetBandwidth(1 << 20);  // 1 MiB/s each way: 256 KiB there and back is at least 0.25 s
  const std::string sent = RandomBytes(256 << 10, 2);
  start = Clock::now();
  std::thread writer([&] { SendAll(fd, sent); });
  EXPECT_TRUE(ReadBytes(fd, sent.size(), milliseconds(30'000)) == sent);
  writer.join();
  EXPECT_GE(Clock::now() - start, milliseconds(240));
  close(fd);
}

TEST(FaultProxy, ABlackholeHoldsEverythingUntilItEndsThenDeliversIt) {
  EchoServer echo;
  FaultProxy proxy(echo.address());
  const int fd = Connect(proxy.address());
  proxy.SetBlackhole(true);
  SendAll(fd, "held");
  EXPECT_EQ(ReadBytes(fd, 4, milliseconds(500)), "");
  const int late = Connect(proxy.address());  // a connection made during the blackhole gets nothing through either
  SendAll(late, "late");
  EXPECT_EQ(ReadBytes(late, 4, milliseconds(300)), "");
  proxy.SetBlackhole(false);
  EXPECT_EQ(ReadBytes(fd, 4, milliseconds(10'000)), "held");
  EXPECT_EQ(ReadBytes(late, 4, milliseconds(10'000)), "late");
  close(fd);
  close(late);
}

// Also when a process was started (plainly, inheriting what it may) while
// the connection was open: it holds none of the proxy's sockets. They were
// once inheritable: the reliability test's actors, started after the learner
// connected, kept its connection open through every reset.
TEST(FaultProxy, ResetAllResetsEveryOpenConnectionAndNewOnesWork) {
  EchoServer echo;
  FaultProxy proxy(echo.address());
  const int fd = Connect(proxy.address());
  SendAll(fd, "a");
  ASSERT_EQ(ReadBytes(fd, 1, milliseconds(10'000)), "a");
  pid_t child = -1;
  char sleep_binary[] = "/bin/sleep", seconds[] = "30";
  char* argv[] = {sleep_binary, seconds, nullptr};
  ASSERT_EQ(posix_spawn(&child, sleep_binary, nullptr, nullptr, argv, environ), 0);
  proxy.ResetAll();
  int error = -1;
  EXPECT_EQ(ReadBytes(fd, 1, milliseconds(10'000), &error), "");
  EXPECT_EQ(error, ECONNRESET);
  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);
  close(fd);
  const int again = Connect(proxy.address());
  SendAll(again, "b");
  EXPECT_EQ(ReadBytes(again, 1, milliseconds(10'000)), "b");
  EXPECT_EQ(proxy.connections_accepted(), 2);
  close(again);
}

}  // namespace
}  // namespace desac::testing
