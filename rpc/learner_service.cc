#include "rpc/learner_service.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "common/deadline.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "job/trainer.h"
#include "rpc/call_limit.h"
#include "rpc/convert.h"
#include "rpc/limits.h"
#include "rpc/refused_call.h"
#include "rpc/server_start.h"
#include "rpc/status.h"
#include "rpc/step_budget.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

class WeightsWriter;

// The RPC logic; the trainer outlives it. SubscribeWeights uses gRPC's
// callback API: a stream waits for the board's next publication without a
// thread or a poll. Thread-safe.
class LearnerServiceImpl final
    : public v1::LearnerService::WithCallbackMethod_SubscribeWeights<v1::LearnerService::Service> {
 public:
  LearnerServiceImpl(job::Trainer* trainer, const LearnerServerOptions& options);
  ~LearnerServiceImpl() override;

  grpc::ServerWriteReactor<v1::Weights>* SubscribeWeights(grpc::CallbackServerContext* context,
                                                          const v1::WeightsRequest* request) override;

  grpc::Status GetStatus(grpc::ServerContext* context, const v1::StatusRequest*, v1::Status* out) override {
    if (grpc::Status a = gate_.Admit(*context); !a.ok()) return a;
    ToProto(Status(), out);
    return grpc::Status::OK;
  }

  job::TrainStatus Status() const {
    job::TrainStatus s = trainer_->Status();
    s.actors_connected = subscribers();
    return s;
  }

  grpc::Status ReportEpisodes(grpc::ServerContext* context, const v1::EpisodeReport* report,
                              v1::ReportSummary*) override {
    if (grpc::Status a = gate_.Admit(*context); !a.ok()) return a;
    absl::StatusOr<std::vector<env::EpisodeRecord>> episodes = EpisodesFromProto(*report, trainer_->options().Bounds());
    absl::Status valid = episodes.status();
    if (valid.ok()) {
      absl::MutexLock lock(&budget_mu_);
      valid = budget_.Charge(report->actor_id(), report->env_steps(), StepBudget::Clock::now());
    }
    if (!valid.ok()) {
      return ToGrpc(absl::InvalidArgumentError(
          fmt::format("episode report of actor {} refused: {}", report->actor_id(), std::string(valid.message()))));
    }
    if (report->evaluation_id() != 0) {
      return ToGrpc(trainer_->ReportEvaluation(report->actor_id(), report->evaluation_id(), *episodes));
    }
    trainer_->ReportEpisodes(report->actor_id(), report->env_steps(), *episodes);
    return grpc::Status::OK;
  }

  // Ends every weights stream with UNAVAILABLE (subscribers may reconnect elsewhere).
  void Stop();
  int subscribers() const {
    absl::MutexLock lock(&mu_);
    return static_cast<int>(writers_.size());
  }
  bool WaitUntilNoSubscribers(std::chrono::steady_clock::time_point deadline) const {
    absl::MutexLock lock(&mu_);
    const auto none = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return writers_.empty(); };
    return mu_.AwaitWithDeadline(absl::Condition(&none), common::AbslDeadline(deadline));
  }

  const job::PolicyBoard& board() const { return trainer_->board(); }
  const model::NetworkOptions& network() const { return trainer_->options().learner.network; }
  bool stopping() const { return stopping_.load(); }
  void Left(WeightsWriter* writer);

 private:
  void WakeWriters();

  job::Trainer* const trainer_;
  TokenGate gate_;
  CallLimit streams_;  // of SubscribeWeights
  std::atomic<bool> stopping_{false};
  int64_t listener_ = 0;
  mutable absl::Mutex mu_;
  std::set<WeightsWriter*> writers_ ABSL_GUARDED_BY(mu_);
  absl::Mutex budget_mu_;
  StepBudget budget_ ABSL_GUARDED_BY(budget_mu_);  // of ReportEpisodes
};

// One SubscribeWeights stream: the newest publication at once, then each
// newer one, until the learner is done (OK), the client cancels or the
// server stops (UNAVAILABLE). At most one write is in flight; a publication
// that arrives meanwhile is sent when it completes (newer ones replace it).
class WeightsWriter final : public grpc::ServerWriteReactor<v1::Weights> {
 public:
  WeightsWriter(LearnerServiceImpl* service, int actor_id, uint64_t instance, std::string peer)
      : service_(service), actor_id_(actor_id), instance_(instance), peer_(std::move(peer)) {}

  int actor_id() const { return actor_id_; }
  uint64_t instance() const { return instance_; }
  const std::string& peer() const { return peer_; }
  // A writer lives until gRPC is done with it (OnDone) and no WakeWriters
  // holds it: WakeWriters wakes writers outside the service's lock, so a
  // writer may leave (OnDone) while it is being woken.
  void Ref() { refs_.fetch_add(1); }
  void Unref() {
    if (refs_.fetch_sub(1) == 1) delete this;
  }

  // Cancelled or finished: its actor is gone even if OnDone has not run yet.
  bool ended() {
    absl::MutexLock lock(&mu_);
    return finished_ || !why_.empty();
  }

  // Sends the newest publication if it is news and no write is in flight;
  // nothing once the stream is finished (so also after OnDone).
  void Wake() {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      if (writing_ || finished_) return;
      if (service_->stopping() || service_->board().closed()) {
        finish = grpc::Status(grpc::StatusCode::UNAVAILABLE, "the learner is shutting down");
      } else if (last_done_) {
        finish = grpc::Status::OK;
      } else {
        const actor::Policy p = service_->board().Latest();
        if (p.serial <= sent_) return;
        sent_ = p.serial;
        last_done_ = p.done;
        ToProto(p, service_->network(), &message_);
        writing_ = true;
      }
      if (finish) finished_ = true;
    }
    // Outside the lock: gRPC may run a reaction on this thread.
    if (finish) {
      Finish(*finish);
    } else {
      StartWrite(&message_);
    }
  }

  void OnWriteDone(bool ok) override {
    bool finish = false;
    {
      absl::MutexLock lock(&mu_);
      writing_ = false;
      if (!ok && !finished_) {
        finished_ = true;
        finish = true;
        why_ = "the actor went away";
      }
    }
    if (finish) Finish(grpc::Status::CANCELLED);
    if (ok) Wake();
  }

  // With a write in flight, its failure finishes the stream.
  void OnCancel() override {
    bool finish = false;
    {
      absl::MutexLock lock(&mu_);
      why_ = "cancelled by the actor";
      finish = !finished_ && !writing_;
      if (finish) finished_ = true;
    }
    if (finish) Finish(grpc::Status::CANCELLED);
  }

  void OnDone() override {
    // Out of the subscribers first: the actor may already be reconnecting.
    service_->Left(this);
    spdlog::info("actor {} left the weights stream ({})", actor_id_, Why());
    Unref();
  }

 private:
  std::string Why() {
    absl::MutexLock lock(&mu_);
    if (!why_.empty()) return why_;
    return last_done_ ? "learner done" : "the learner is shutting down";
  }

  LearnerServiceImpl* const service_;
  const int actor_id_;
  const uint64_t instance_;
  const std::string peer_;
  std::atomic<int> refs_{1};  // gRPC's, until OnDone
  absl::Mutex mu_;
  v1::Weights message_;  // the write in flight; touched only while no write is
  int64_t sent_ ABSL_GUARDED_BY(mu_) = 0;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  bool last_done_ ABSL_GUARDED_BY(mu_) = false;
  std::string why_ ABSL_GUARDED_BY(mu_);  // the stream ended because
};

LearnerServiceImpl::LearnerServiceImpl(job::Trainer* trainer, const LearnerServerOptions& options)
    : trainer_(trainer), gate_(options.security.token, "learner"), streams_("learner", options.max_calls) {
  listener_ = trainer_->board().AddListener([this] { WakeWriters(); });
}

LearnerServiceImpl::~LearnerServiceImpl() { trainer_->board().RemoveListener(listener_); }

grpc::ServerWriteReactor<v1::Weights>* LearnerServiceImpl::SubscribeWeights(grpc::CallbackServerContext* context,
                                                                            const v1::WeightsRequest* request) {
  grpc::Status s = gate_.Admit(*context);
  if (s.ok() && (request->actor_id() < 0 || request->have_version() < -1)) {
    s = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                     fmt::format("weights request refused: actor_id must be >= 0 (got {}) and have_version >= -1 "
                                 "(got {})",
                                 request->actor_id(), request->have_version()));
  }
  if (s.ok()) s = streams_.Take();
  if (!s.ok()) return new RefusedCall<grpc::ServerWriteReactor<v1::Weights>>(s);
  auto* writer = new WeightsWriter(this, request->actor_id(), request->instance(), context->peer());
  {
    absl::MutexLock lock(&mu_);
    // Another live process with this id: its twin would feed the replay the
    // same transitions (their streams come from seed and id alone).
    for (WeightsWriter* w : writers_) {
      if (w->actor_id() == request->actor_id() && w->instance() != request->instance() && w->instance() != 0 &&
          request->instance() != 0 && !w->ended()) {
        s = grpc::Status(grpc::StatusCode::ALREADY_EXISTS,
                         fmt::format("actor id {} is already connected from {}; give each actor its own --id (or "
                                     "--id-from-hostname on distinct hosts)",
                                     request->actor_id(), w->peer()));
      }
    }
    if (s.ok()) writers_.insert(writer);
  }
  if (!s.ok()) {
    delete writer;
    streams_.Release();
    spdlog::warn("learner: refused actor {} from {}: {}", request->actor_id(), context->peer(), s.error_message());
    return new RefusedCall<grpc::ServerWriteReactor<v1::Weights>>(s);
  }
  spdlog::info("actor {} subscribed to the weights (has version {}, from {})", request->actor_id(),
               request->have_version(), context->peer());
  writer->Wake();
  return writer;
}

void LearnerServiceImpl::Left(WeightsWriter* writer) {
  {
    absl::MutexLock lock(&mu_);
    writers_.erase(writer);
  }
  streams_.Release();
}

void LearnerServiceImpl::WakeWriters() {
  // Held, then woken outside mu_: Wake calls into gRPC, which may run a
  // reaction (OnDone takes mu_) on this thread.
  std::vector<WeightsWriter*> writers;
  {
    absl::MutexLock lock(&mu_);
    for (WeightsWriter* w : writers_) {
      w->Ref();
      writers.push_back(w);
    }
  }
  for (WeightsWriter* w : writers) {
    w->Wake();
    w->Unref();
  }
}

void LearnerServiceImpl::Stop() {
  stopping_.store(true);
  WakeWriters();
}

absl::Status LearnerServerOptions::Validate() const {
  if (listen.empty() || listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("listen address '{}' is not host:port", listen));
  }
  if (max_message_bytes < 1024 || max_calls < 1 || keepalive_ms < 100) {
    return absl::InvalidArgumentError(
        "max_message_bytes (>= 1024), max_calls (>= 1) and keepalive_ms (>= 100) must be positive");
  }
  return absl::OkStatus();
}

LearnerServer::~LearnerServer() {
  if (server_ != nullptr) Stop();  // else a BuildAndStart that failed: nothing runs
}

absl::StatusOr<std::unique_ptr<LearnerServer>> LearnerServer::BuildAndStart(const LearnerServerOptions& options,
                                                                            job::Trainer* trainer) {
  if (auto s = options.Validate(); !s.ok()) return s;
  // The weights message is the largest the learner sends; it must fit the cap.
  if (const actor::Policy latest = trainer->board().Latest(); latest.weights) {
    v1::Weights message;
    ToProto(latest, trainer->options().learner.network, &message);
    if (message.ByteSizeLong() > static_cast<size_t>(options.max_message_bytes) / 2) {
      return absl::InvalidArgumentError(
          fmt::format("the policy's weights message is {} bytes, more than half of --max-message-bytes {}",
                      message.ByteSizeLong(), options.max_message_bytes));
    }
  }
  std::unique_ptr<LearnerServer> l(new LearnerServer());
  l->service_ = std::make_unique<LearnerServiceImpl>(trainer, options);
  absl::StatusOr<StartedServer> started =
      StartServer("learner", options.listen, options.security, options.max_message_bytes, options.keepalive_ms,
                  l->service_.get(), options.metrics.get());
  if (!started.ok()) return started.status();
  l->server_ = std::move(started->server);
  l->port_ = started->port;
  return l;
}

void LearnerServer::Stop() {
  absl::MutexLock lock(&mu_);
  if (stopped_) return;
  stopped_ = true;
  service_->Stop();  // weights streams end now
  server_->Shutdown(std::chrono::system_clock::now() + kShutdownGrace);
}

int LearnerServer::actors_connected() const { return service_->subscribers(); }

job::TrainStatus LearnerServer::Status() const { return service_->Status(); }

bool LearnerServer::WaitUntilNoSubscribers(std::chrono::steady_clock::time_point deadline) const {
  return service_->WaitUntilNoSubscribers(deadline);
}

}  // namespace desac::rpc
