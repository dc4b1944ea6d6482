// Clients of the two services for commands and tests: one call each, with a
// deadline, errors as absl::Status whose message names the server and the
// call. The actor's long-lived streams are in remote_actor.h and
// remote_sampler.h.
//
// Thread-safe (as gRPC stubs are).
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "job/train_status.h"
#include "replay/batch_source.h"
#include "rpc/auth.h"

namespace desac::rpc {

class LearnerClient {
 public:
  LearnerClient(std::string address, const ClientSecurity& security);
  ~LearnerClient();
  // LearnerService.GetStatus.
  absl::StatusOr<job::TrainStatus> GetStatus(std::chrono::milliseconds timeout) const;

 private:
  struct Stub;
  const std::string address_;
  const bool tls_;
  std::unique_ptr<Stub> stub_;
};

class ReplayClient {
 public:
  ReplayClient(std::string address, const ClientSecurity& security);
  ~ReplayClient();
  // ReplayService.Info.
  absl::StatusOr<replay::ReplayInfo> Info(std::chrono::milliseconds timeout) const;

 private:
  struct Stub;
  const std::string address_;
  const bool tls_;
  std::unique_ptr<Stub> stub_;
};

}  // namespace desac::rpc
