// The learner's publications for a remote actor: the SubscribeWeights stream,
// read by a thread of its own, reconnected with backoff; the newest usable
// policy is what Newest() gives the actor loop.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <optional>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "actor/actor_loop.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "model/model_options.h"
#include "rpc/actor_calls.h"
#include "rpc/convert.h"
#include "rpc/reconnect.h"
#include "rpc/remote_actor.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// Thread-safe; `learner` is any stub (a test's in-process fake).
class RemotePolicySource final : public actor::PolicySource {
 public:
  RemotePolicySource(const RemoteActorOptions& o, Calls& calls, RemoteActorCounters& counters,
                     std::unique_ptr<v1::LearnerService::StubInterface> learner)
      : o_(o), calls_(calls), counters_(counters), stub_(std::move(learner)), instance_(NewProcessId()) {}

  // Reads the stream until the learner is done, the weights are unusable or
  // the actor stops; reconnects in between.
  void Subscribe() {
    OutageLog outage(fmt::format("actor {}", o_.core.id), "learner " + o_.learner);
    Backoff backoff(o_.first_backoff_ms, o_.max_backoff_ms);
    while (true) {
      grpc::ClientContext context;
      if (!calls_.Open(&context)) return;
      v1::WeightsRequest request;
      request.set_have_version(counters_.policy_version.load());
      request.set_actor_id(o_.core.id);
      request.set_instance(instance_);
      std::unique_ptr<grpc::ClientReaderInterface<v1::Weights>> reader = stub_->SubscribeWeights(&context, request);
      v1::Weights message;
      bool done = false, unusable = false;
      while (!done && !unusable && reader->Read(&message)) {
        outage.Succeeded();
        backoff.Reset();
        done = message.done();  // the final publication: nothing more to act with
        if (!done) unusable = !Store(message);
      }
      if (done || unusable) context.TryCancel();
      const grpc::Status status = reader->Finish();
      calls_.Close(&context);
      if (done) {
        // The run ends after its step; a run held up longer (by a full replay) is halted.
        spdlog::info("actor {}: the learner is done; stopping", o_.core.id);
        if (counters_.policy_version.load() < 0) {  // never acted: nothing to acknowledge
          calls_.Halt();
          return;
        }
        calls_.Finishing();
        if (calls_.Wait(std::chrono::milliseconds(o_.finish_wait_ms))) calls_.Halt();
        return;
      }
      if (unusable) {
        calls_.Halt();
        return;
      }
      if (calls_.stopping()) return;
      if (!Retryable(status)) {
        Fail(CallError("learner " + o_.learner, "the weights stream", status, o_.security.tls.ClientOn()));
        calls_.Halt();
        return;
      }
      outage.Failed(status, o_.max_backoff_ms);
      if (!calls_.Wait(backoff.Next())) return;
    }
  }

  // Blocks until the first publication: the network of the learner.
  // Cancelled if stopped first; FailedPrecondition for unusable weights.
  absl::StatusOr<model::NetworkOptions> WaitFirst() {
    spdlog::info("actor {}: waiting for weights from learner {}", o_.core.id, o_.learner);
    const Calls::Blocked blocked(calls_, fmt::format("the first weights from learner {}", o_.learner));
    absl::MutexLock lock(&mu_);
    const auto arrived = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return !fatal_.ok() || latest_.serial > 0 || halted_;
    };
    mu_.Await(absl::Condition(&arrived));
    if (!fatal_.ok()) return fatal_;
    if (latest_.serial == 0) return absl::CancelledError("stopped");
    return network_;
  }
  // Ends WaitFirst() (after Calls::Halt()).
  void Halted() {
    absl::MutexLock lock(&mu_);
    halted_ = true;
  }

  absl::StatusOr<std::optional<actor::Policy>> Newest(int64_t applied) override {
    absl::MutexLock lock(&mu_);
    if (!fatal_.ok()) return fatal_;
    if (calls_.finishing()) return absl::CancelledError("stopping");
    if (latest_.serial == applied) return std::nullopt;
    counters_.policy_version.store(latest_.weights->version);
    if (latest_.env_parameters != applied_parameters_) {
      spdlog::info("actor {}: environment {} (curriculum stage {}) from weights version {}", o_.core.id,
                   EnvParametersText(latest_.env_parameters), latest_.curriculum_stage, latest_.weights->version);
      applied_parameters_ = latest_.env_parameters;
    }
    return latest_;
  }
  std::string applied_parameters() const {
    absl::MutexLock lock(&mu_);
    return EnvParametersText(applied_parameters_);
  }

 private:
  void Fail(absl::Status s) {
    absl::MutexLock lock(&mu_);
    fatal_ = std::move(s);
  }
  // Makes `message` the newest policy; false (and fatal_ set) if it is unusable.
  bool Store(const v1::Weights& message) {
    absl::StatusOr<model::WeightsSnapshot> weights = WeightsFromProto(message);
    absl::StatusOr<model::NetworkOptions> network = NetworkFromProto(message.network());
    absl::MutexLock lock(&mu_);
    if (!weights.ok() || !network.ok()) {
      fatal_ = absl::FailedPreconditionError(
          fmt::format("weights from learner {} unusable: {}", o_.learner,
                      std::string((weights.ok() ? network.status() : weights.status()).message())));
      return false;
    }
    if (latest_.serial > 0 && weights->version < latest_.weights->version) {
      // A learner restarted from an older checkpoint publishes above what it
      // published before (Learner::RaiseVersionsAbove); anything else is not
      // newer than what this actor holds.
      spdlog::warn("actor {}: ignoring weights version {}, older than the version {} it holds", o_.core.id,
                   weights->version, latest_.weights->version);
      return true;
    }
    if (latest_.serial == 0) network_ = *network;
    latest_.weights = std::make_shared<const model::WeightsSnapshot>(std::move(*weights));
    latest_.env_parameters = EnvParameters(message.env_parameters().begin(), message.env_parameters().end());
    latest_.curriculum_stage = message.curriculum_stage();
    latest_.random_actions = message.random_actions();
    latest_.evaluation.reset();
    if (message.has_evaluation()) {
      latest_.evaluation = actor::EvaluationRequest{message.evaluation().id(), message.evaluation().episodes(),
                                                    message.evaluation().seed()};
    }
    ++latest_.serial;
    return true;
  }

  const RemoteActorOptions& o_;
  Calls& calls_;
  RemoteActorCounters& counters_;
  const std::unique_ptr<v1::LearnerService::StubInterface> stub_;
  const uint64_t instance_;  // tells the learner a reconnect from a twin with this id
  mutable absl::Mutex mu_;
  actor::Policy latest_ ABSL_GUARDED_BY(mu_);
  model::NetworkOptions network_ ABSL_GUARDED_BY(mu_);  // of the first publication
  absl::Status fatal_ ABSL_GUARDED_BY(mu_);
  bool halted_ ABSL_GUARDED_BY(mu_) = false;
  EnvParameters applied_parameters_ ABSL_GUARDED_BY(mu_);
};

}  // namespace desac::rpc
