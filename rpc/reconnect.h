// How every client of the service handles a failed call: one classification
// (retry, or stop with one line that says why), waits that double from a
// first to a last value, and a log that says once that a server is
// unavailable and once that it is back, not every retry.
//
// Not thread-safe: one per retrying loop.
#pragma once

#include <grpcpp/support/status.h>

#include <algorithm>
#include <chrono>
#include <string>

#include "absl/status/status.h"
#include "fmt/format.h"
#include "rpc/status.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// A message over a size limit: gRPC's own check of --max-message-bytes
// ("Received message larger than max (N vs. M)", "Sent message larger than
// max"). The one RESOURCE_EXHAUSTED no retry can change.
inline bool TooLarge(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED &&
         s.error_message().find("larger than max") != std::string::npos;
}

// Whether a failed call can succeed if tried again: the server is away or
// slow (UNAVAILABLE, DEADLINE_EXCEEDED, a reset stream) or over a quota that
// frees up (RESOURCE_EXHAUSTED: --max-calls, --max-in-flight-bytes; gRPC's
// status guide: retry with backoff), not refusing what it was sent or who
// sent it (a message TooLarge, INVALID_ARGUMENT, UNAUTHENTICATED,
// PERMISSION_DENIED, UNIMPLEMENTED, FAILED_PRECONDITION, ...).
inline bool Retryable(const grpc::Status& s) {
  switch (s.error_code()) {
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return !TooLarge(s);
    case grpc::StatusCode::INVALID_ARGUMENT:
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

// The one line a client reports a failed call with, in every client: "PEER
// refused CALL (CODE: MESSAGE)" or, for a server away or slow, "PEER did not
// answer CALL (...)", with the gRPC code kept, and the flags to check: the
// token for a refused one, the TLS settings for an unreachable one (a TLS
// mismatch reads like a server that is not there).
inline absl::Status CallError(const std::string& peer, const std::string& call, const grpc::Status& s, bool tls) {
  std::string hint;
  switch (s.error_code()) {
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      hint = "; give the server's token with --token-file FILE (or DESAC_TOKEN) and, for mTLS, --tls-cert/--tls-key";
      break;
    case grpc::StatusCode::UNAVAILABLE:
      hint = tls ? "; is it running and serving TLS with a certificate signed by --tls-ca, and (if it has --mtls) do "
                   "--tls-cert/--tls-key hold one it trusts?"
                 : "; is it running, and without TLS (else give --tls-ca)?";
      break;
    default:
      break;
  }
  return absl::Status(FromGrpc(s).code(),
                      fmt::format("{} {} {} ({}: {}){}", peer, Retryable(s) ? "did not answer" : "refused", call,
                                  static_cast<int>(s.error_code()), s.error_message(), hint));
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
