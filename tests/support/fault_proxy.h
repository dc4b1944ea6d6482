// A TCP proxy that injects network faults between two processes on
// loopback, where `tc netem` is not available: a one-way delay, a bandwidth
// cap, connection resets and a blackhole (bytes held, nothing delivered,
// connections left open, as a partition looks to both ends). It never drops
// or duplicates a byte of a connection that stays up: what it holds is
// delivered, in order, once the fault ends, as TCP retransmission would.
//
// Thread-safe. Each connection is two pumps (one a direction), each a reader
// and a writer thread; the proxy is for tests and benchmarks, not for load.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace desac::testing {

class FaultProxy {
 public:
  // Listens on 127.0.0.1 (an ephemeral port) and forwards every connection
  // to `target`, "HOST:PORT" with a numeric IPv4 host. Aborts the test process
  // if it cannot listen (a test has nothing to do without it).
  explicit FaultProxy(const std::string& target);
  ~FaultProxy();
  FaultProxy(const FaultProxy&) = delete;
  FaultProxy& operator=(const FaultProxy&) = delete;

  // "127.0.0.1:PORT", for the client's flag.
  std::string address() const;

  // Each byte is delivered `one_way` after the proxy read it, both directions
  // (a round trip gains twice this).
  void SetDelay(std::chrono::milliseconds one_way);
  // At most this many bytes a second per direction of each connection; 0: no cap.
  void SetBandwidth(int64_t bytes_per_second);
  // Every open connection is closed with a TCP reset on both sides (what is
  // held for it is dropped with it, as a reset's peer loses its unacknowledged data).
  void ResetAll();
  // While on, nothing is delivered in either direction and new connections
  // are accepted but get nothing through; off delivers what was held.
  void SetBlackhole(bool on);

  int64_t connections_accepted() const { return accepted_.load(); }
  int64_t bytes_forwarded() const { return forwarded_.load(); }

 private:
  struct Connection;
  void Accept();
  void Pump(Connection* c, int direction);
  void Deliver(Connection* c, int direction);
  void Reap(bool all);

  std::string target_host_;
  int target_port_ = 0;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::atomic<int64_t> accepted_{0}, forwarded_{0};

  std::mutex mu_;  // the settings and the connection list; notified on every change
  std::condition_variable changed_;
  std::chrono::milliseconds delay_{0};
  int64_t bandwidth_ = 0;
  bool blackhole_ = false;
  std::list<std::unique_ptr<Connection>> connections_;
  std::thread acceptor_;
};

}  // namespace desac::testing
