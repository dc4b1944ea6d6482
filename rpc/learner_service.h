// The learner's gRPC face (LearnerService of proto/desac.proto): streams the
// trainer's policy publications to subscribed actors, takes their episode
// reports and answers GetStatus, with the health service and reflection.
//
// LearnerServer is thread-safe; Stop() is idempotent and called by the destructor.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "job/train_status.h"
#include "rpc/auth.h"
#include "rpc/limits.h"

namespace grpc {
class Server;
}

namespace desac::job {
class Trainer;
}

namespace desac::rpc {

class ServerMetrics;

struct LearnerServerOptions {
  // host:port; port 0 picks a free one. Loopback unless told otherwise.
  std::string listen = "127.0.0.1:0";
  // Largest message accepted or sent: weights (a policy of hidden 64 is
  // ~20 KiB; Start refuses a cap below twice the policy's) and episode reports
  // (an actor sends at most 100,000 episodes, ~1.2 MB, at once).
  int max_message_bytes = kDefaultMaxMessageBytes;
  ServerSecurity security;
  // Where the server records its calls (and the replay its refused chunks); none if null.
  std::shared_ptr<ServerMetrics> metrics;
  // Weights streams held open at once; beyond it RESOURCE_EXHAUSTED.
  int max_calls = 256;
  // Idle connections are pinged after this long and dropped if silent as long again (StartServer).
  int keepalive_ms = 10'000;

  absl::Status Validate() const;
};

class LearnerServiceImpl;

class LearnerServer {
 public:
  // A running server of `trainer` (which must outlive it), or nothing.
  // InvalidArgument for bad options or weights over half the message cap,
  // Unavailable if the address cannot be bound.
  static absl::StatusOr<std::unique_ptr<LearnerServer>> BuildAndStart(const LearnerServerOptions& options,
                                                                      job::Trainer* trainer);
  ~LearnerServer();
  LearnerServer(const LearnerServer&) = delete;
  LearnerServer& operator=(const LearnerServer&) = delete;

  // The bound port.
  int port() const { return port_; }
  // Ends the weights streams (subscribers see UNAVAILABLE and may reconnect
  // elsewhere), then shuts gRPC down with a short deadline. Idempotent.
  void Stop();

  // Actors subscribed to the weights now.
  int actors_connected() const;
  // What GetStatus answers.
  job::TrainStatus Status() const;
  // Waits until every subscriber has left (after the final publication) or
  // the deadline passes; whether they left.
  bool WaitUntilNoSubscribers(std::chrono::steady_clock::time_point deadline) const;

 private:
  LearnerServer() = default;

  // Set before BuildAndStart returns and never again, so read without a lock.
  std::unique_ptr<LearnerServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;  // after service_: goes first
  int port_ = 0;
  absl::Mutex mu_;
  bool stopped_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace desac::rpc
