// How many calls a server holds open at once (streams, and calls waiting for
// the rate limiter): each holds memory, so a client that opens them without
// end is refused with RESOURCE_EXHAUSTED instead. Thread-safe.
#pragma once

#include <grpcpp/support/status.h>

#include <atomic>
#include <string>
#include <utility>

#include "fmt/format.h"

namespace desac::rpc {

class CallLimit {
 public:
  CallLimit(std::string server, int max) : server_(std::move(server)), max_(max) {}

  // OK with a slot taken (give it back with Release), or RESOURCE_EXHAUSTED.
  grpc::Status Take() {
    int open = open_.load();
    do {
      if (open >= max_) {
        return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            fmt::format("{}: {} calls open, its limit (--max-calls); try again later", server_, open));
      }
    } while (!open_.compare_exchange_weak(open, open + 1));
    return grpc::Status::OK;
  }
  void Release() { open_.fetch_sub(1); }
  int open() const { return open_.load(); }

 private:
  const std::string server_;
  const int max_;
  std::atomic<int> open_{0};
};

}  // namespace desac::rpc
