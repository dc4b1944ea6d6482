#include "tests/support/fault_proxy.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <deque>

namespace desac::testing {
namespace {

using Clock = std::chrono::steady_clock;

// How often a blocked read, write or accept looks at the proxy's flags.
constexpr int kPollMs = 20;
constexpr size_t kReadBytes = 64 * 1024;

[[noreturn]] void Die(const char* what) {
  std::perror(what);
  std::abort();
}

void SetNonBlocking(int fd) { fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK); }

void SetNoDelay(int fd) {
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
}

// close() after SO_LINGER 0 sends a TCP reset instead of a FIN.
void CloseWithReset(int fd) {
  const linger l{1, 0};
  setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  close(fd);
}

}  // namespace

struct FaultProxy::Connection {
  struct Chunk {
    Clock::time_point due;
    std::string bytes;
  };
  struct Direction {
    std::deque<Chunk> queue;  // under the proxy's mu_
    bool eof = false;         // under the proxy's mu_: the source closed its side
    std::thread reader, writer;
  };
  int fd[2] = {-1, -1};    // 0: the client's socket, 1: the target's
  Direction direction[2];  // 0: client -> target, 1: target -> client
  std::atomic<bool> reset{false};
  std::atomic<int> threads_done{0};
};

FaultProxy::FaultProxy(const std::string& target) {
  const size_t colon = target.rfind(':');
  if (colon == std::string::npos) Die("FaultProxy: target is not HOST:PORT");
  target_host_ = target.substr(0, colon);
  target_port_ = std::atoi(target.c_str() + colon + 1);
  // Close-on-exec, like every socket here: a process the test starts must not
  // hold a copy, or closing ours sends no reset.
  listen_fd_ = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) Die("FaultProxy: socket");
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  if (bind(listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) Die("FaultProxy: bind");
  if (listen(listen_fd_, 64) != 0) Die("FaultProxy: listen");
  socklen_t length = sizeof a;
  getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&a), &length);
  port_ = ntohs(a.sin_port);
  acceptor_ = std::thread(&FaultProxy::Accept, this);
}

FaultProxy::~FaultProxy() {
  stopping_.store(true);
  changed_.notify_all();
  acceptor_.join();
  Reap(/*all=*/true);
  close(listen_fd_);
}

std::string FaultProxy::address() const { return "127.0.0.1:" + std::to_string(port_); }

void FaultProxy::SetDelay(std::chrono::milliseconds one_way) {
  std::lock_guard<std::mutex> lock(mu_);
  delay_ = one_way;
  changed_.notify_all();
}

void FaultProxy::SetBandwidth(int64_t bytes_per_second) {
  std::lock_guard<std::mutex> lock(mu_);
  bandwidth_ = bytes_per_second;
  changed_.notify_all();
}

void FaultProxy::SetBlackhole(bool on) {
  std::lock_guard<std::mutex> lock(mu_);
  blackhole_ = on;
  changed_.notify_all();
}

void FaultProxy::ResetAll() {
  std::list<std::unique_ptr<Connection>> open;
  {
    std::lock_guard<std::mutex> lock(mu_);
    open.swap(connections_);
    for (auto& c : open) c->reset.store(true);
    changed_.notify_all();
  }
  for (auto& c : open) {
    for (Connection::Direction& d : c->direction) {
      d.reader.join();
      d.writer.join();
    }
    for (int fd : c->fd) CloseWithReset(fd);
  }
}

// Joins and closes the connections whose four threads are done (all of them
// when `all`: the proxy is stopping and every thread ends on its own).
void FaultProxy::Reap(bool all) {
  std::list<std::unique_ptr<Connection>> done;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto it = connections_.begin(); it != connections_.end();) {
      if (all || (*it)->threads_done.load() == 4) {
        done.push_back(std::move(*it));
        it = connections_.erase(it);
      } else {
        ++it;
      }
    }
  }
  for (auto& c : done) {
    for (Connection::Direction& d : c->direction) {
      d.reader.join();
      d.writer.join();
    }
    for (int fd : c->fd) c->reset.load() ? CloseWithReset(fd) : (void)close(fd);
  }
}

void FaultProxy::Accept() {
  while (!stopping_.load()) {
    Reap(/*all=*/false);
    pollfd p{listen_fd_, POLLIN, 0};
    if (poll(&p, 1, kPollMs) <= 0) continue;
    const int client = accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (client < 0) continue;
    const int server = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(target_port_));
    inet_pton(AF_INET, target_host_.c_str(), &a.sin_addr);
    if (connect(server, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {  // the target is down: so are we
      close(server);
      CloseWithReset(client);
      continue;
    }
    accepted_.fetch_add(1);
    auto c = std::make_unique<Connection>();
    c->fd[0] = client;
    c->fd[1] = server;
    for (int fd : c->fd) {
      SetNonBlocking(fd);
      SetNoDelay(fd);
    }
    std::lock_guard<std::mutex> lock(mu_);
    for (int d : {0, 1}) {
      c->direction[d].reader = std::thread(&FaultProxy::Pump, this, c.get(), d);
      c->direction[d].writer = std::thread(&FaultProxy::Deliver, this, c.get(), d);
    }
    connections_.push_back(std::move(c));
  }
}

// Reads direction `d`'s source into its queue, each chunk stamped with the
// time it is due; at the source's end marks eof, at an error resets the connection.
void FaultProxy::Pump(Connection* c, int d) {
  const int source = c->fd[d];
  std::string buffer(kReadBytes, '\0');
  while (!stopping_.load() && !c->reset.load()) {
    pollfd p{source, POLLIN, 0};
    if (poll(&p, 1, kPollMs) <= 0) continue;
    const ssize_t n = recv(source, buffer.data(), buffer.size(), 0);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
    std::lock_guard<std::mutex> lock(mu_);
    if (n > 0) {
      c->direction[d].queue.push_back({Clock::now() + delay_, buffer.substr(0, static_cast<size_t>(n))});
    } else if (n == 0) {
      c->direction[d].eof = true;
    } else {
      c->reset.store(true);  // the source reset its side: so does the proxy to the other
    }
    changed_.notify_all();
    if (n <= 0) break;
  }
  c->threads_done.fetch_add(1);
}

// Writes direction `d`'s due chunks to its destination, paced to the
// bandwidth, holding them while the blackhole is on; passes an eof on.
void FaultProxy::Deliver(Connection* c, int d) {
  const int destination = c->fd[1 - d];
  Connection::Direction& dir = c->direction[d];
  Clock::time_point next_send = Clock::now();
  while (true) {
    std::string bytes;
    int64_t bandwidth = 0;
    {
      std::unique_lock<std::mutex> lock(mu_);
      while (true) {
        if (stopping_.load() || c->reset.load()) break;
        if (!blackhole_ && !dir.queue.empty() && dir.queue.front().due <= Clock::now()) break;
        if (!blackhole_ && dir.queue.empty() && dir.eof) break;
        if (!blackhole_ && !dir.queue.empty()) {
          changed_.wait_until(lock, dir.queue.front().due);
        } else {
          changed_.wait_for(lock, std::chrono::milliseconds(kPollMs));
        }
      }
      if (stopping_.load() || c->reset.load()) break;
      if (dir.queue.empty()) {  // eof, everything delivered
        shutdown(destination, SHUT_WR);
        break;
      }
      bytes = std::move(dir.queue.front().bytes);
      dir.queue.pop_front();
      bandwidth = bandwidth_;
    }
    // A capped direction sends 10 ms worth at a time, each when it is due.
    const size_t piece = bandwidth > 0 ? static_cast<size_t>(std::max<int64_t>(1, bandwidth / 100)) : bytes.size();
    size_t sent = 0;
    while (sent < bytes.size() && !stopping_.load() && !c->reset.load()) {
      if (bandwidth > 0) std::this_thread::sleep_until(next_send);
      const size_t want = std::min(piece, bytes.size() - sent);
      pollfd p{destination, POLLOUT, 0};
      if (poll(&p, 1, kPollMs) <= 0) continue;
      const ssize_t n = send(destination, bytes.data() + sent, want, MSG_NOSIGNAL);
      if (n < 0) {
        if (errno == EAGAIN || errno == EINTR) continue;
        c->reset.store(true);
        changed_.notify_all();
        break;
      }
      sent += static_cast<size_t>(n);
      forwarded_.fetch_add(n);
      if (bandwidth > 0) {
        next_send = std::max(next_send, Clock::now() - std::chrono::milliseconds(10)) +
                    std::chrono::microseconds(n * 1'000'000 / bandwidth);
      }
    }
  }
  c->threads_done.fetch_add(1);
}

}  // namespace desac::testing
