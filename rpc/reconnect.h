// How every client of the service handles a failed call: one classification
// (retry, or stop with one line that says why), waits that double from a
// first to a last value, and a log that says once that a server is
// unavailable and once that it is back, not every retry.
//
// Not thread-safe: one per retrying loop.
#pragma once

#include <algorithm>
#include <chrono>
#include <string>

#include <grpcpp/support/status.h>

#include "absl/status/status.h"
#include "fmt/format.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// Whether a failed call can succeed if tried again: the server is away or
// slow (UNAVAILABLE, DEADLINE_EXCEEDED, a reset stream), not refusing what it
// was sent or who sent it (INVALID_ARGUMENT, RESOURCE_EXHAUSTED,
// UNAUTHENTICATED, PERMISSION_DENIED, UNIMPLEMENTED, FAILED_PRECONDITION, ...).
inline bool Retryable(const grpc::Status& s) {
  switch (s.error_code()) {
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
    case grpc::StatusCode::UNIMPLEMENTED:
    case grpc::StatusCode::FAILED_PRECONDITION:
    case grpc::StatusCode::OUT_OF_RANGE:
    case grpc::StatusCode::NOT_FOUND:
    case grpc::StatusCode::ALREADY_EXISTS:
      return false;
    default:
      return true;
  }
}

// The error a client stops with after `call` to `peer` failed for good
// (!Retryable): one line that names the peer and, for a refused token or
// certificate, the flags that set them. FailedPrecondition.
inline absl::Status StopError(const std::string& peer, const std::string& call, const grpc::Status& s) {
  std::string hint;
  if (s.error_code() == grpc::StatusCode::UNAUTHENTICATED || s.error_code() == grpc::StatusCode::PERMISSION_DENIED) {
    hint = "; give the server's token with --token-file FILE (or DESAC_TOKEN) and, for mTLS, --tls-cert/--tls-key";
  }
  return absl::FailedPreconditionError(
      fmt::format("{} refused {} ({}){}", peer, call, s.error_message().empty() ? std::to_string(s.error_code())
                                                                                 : s.error_message(),
                  hint));
}

class Backoff {
 public:
  Backoff(int first_ms, int max_ms) : first_(first_ms), max_(max_ms), next_(first_ms) {}
  // The wait before the next retry; each call doubles the one after.
  std::chrono::milliseconds Next() {
    const std::chrono::milliseconds wait = next_;
    next_ = std::min(2 * next_, max_);
    return wait;
  }
  void Reset() { next_ = first_; }

 private:
  const std::chrono::milliseconds first_, max_;
  std::chrono::milliseconds next_;
};

class OutageLog {
 public:
  // Lines read "WHO: WHAT unavailable (...)" and "WHO: WHAT reachable again".
  OutageLog(std::string who, std::string what) : who_(std::move(who)), what_(std::move(what)) {}
  // `retry_ms`: the longest wait between retries, for the reader of the log.
  void Failed(const grpc::Status& status, int retry_ms) {
    if (down_) return;
    down_ = true;
    spdlog::warn("{}: {} unavailable ({}); retrying, at most {} ms apart", who_, what_, status.error_message(),
                 retry_ms);
  }
  void Succeeded() {
    if (down_) spdlog::info("{}: {} reachable again", who_, what_);
    down_ = false;
  }

 private:
  const std::string who_, what_;
  bool down_ = false;
};

}  // namespace desac::rpc
