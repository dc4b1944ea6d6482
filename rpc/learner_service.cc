#include "rpc/learner_service.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <condition_variable>
#include <chrono>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/convert.h"
#include "rpc/server_start.h"
#include "rpc/status.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {
namespace {

// How often a waiting weights stream looks at cancellation and Stop().
constexpr auto kWaitSlice = std::chrono::milliseconds(200);

}  // namespace

// The RPC logic; the trainer outlives it. Thread-safe.
class LearnerServiceImpl final : public v1::LearnerService::Service {
 public:
  explicit LearnerServiceImpl(job::Trainer* trainer) : trainer_(trainer) {}

  grpc::Status SubscribeWeights(grpc::ServerContext* context, const v1::WeightsRequest* request,
                                grpc::ServerWriter<v1::Weights>* writer) override {
    const int id = request->actor_id();
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++subscribers_;
    }
    spdlog::info("actor {} subscribed to the weights (has version {}, from {})", id, request->have_version(),
                 context->peer());
    const grpc::Status status = Stream(context, writer);
    {
      std::lock_guard<std::mutex> lock(mu_);
      --subscribers_;
    }
    left_.notify_all();
    spdlog::info("actor {} left the weights stream ({})", id, status.ok() ? std::string("learner done") : status.error_message());
    return status;
  }

  grpc::Status GetStatus(grpc::ServerContext*, const v1::StatusRequest*, v1::Status* out) override {
    job::TrainStatus s = trainer_->Status();
    s.actors_connected = subscribers();
    ToProto(s, out);
    return grpc::Status::OK;
  }

  grpc::Status ReportEpisodes(grpc::ServerContext*, const v1::EpisodeReport* report, v1::ReportSummary*) override {
    absl::StatusOr<std::vector<env::EpisodeRecord>> episodes =
        EpisodesFromProto(*report, env::OutputBoundsOf(trainer_->options().env));
    if (!episodes.ok()) {
      return ToGrpc(absl::InvalidArgumentError(fmt::format("episode report of actor {} refused: {}",
                                                           report->actor_id(), std::string(episodes.status().message()))));
    }
    trainer_->ReportEpisodes(report->env_steps(), *episodes);
    return grpc::Status::OK;
  }

  void Stop() { stopping_.store(true); }
  int subscribers() const {
    std::lock_guard<std::mutex> lock(mu_);
    return subscribers_;
  }
  bool WaitUntilNoSubscribers(std::chrono::steady_clock::time_point deadline) const {
    std::unique_lock<std::mutex> lock(mu_);
    return left_.wait_until(lock, deadline, [&] { return subscribers_ == 0; });
  }

 private:
  // The newest publication at once, then each newer one, until the learner is
  // done (OK), the client cancels or the server stops (UNAVAILABLE).
  grpc::Status Stream(grpc::ServerContext* context, grpc::ServerWriter<v1::Weights>* writer) {
    const job::PolicyBoard& board = trainer_->board();
    const model::NetworkOptions& network = trainer_->options().learner.network;
    int64_t sent = 0;
    v1::Weights message;
    while (true) {
      if (context->IsCancelled()) return grpc::Status::CANCELLED;
      if (stopping_.load() || board.closed()) {
        return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the learner is shutting down");
      }
      actor::Policy p;
      if (!board.WaitNewer(sent, std::chrono::steady_clock::now() + kWaitSlice, &p)) continue;
      sent = p.serial;
      ToProto(p, network, &message);
      // The next publication is read only after this write completed.
      if (!writer->Write(message)) return grpc::Status::CANCELLED;
      if (p.done) return grpc::Status::OK;
    }
  }

  job::Trainer* const trainer_;
  mutable std::mutex mu_;
  mutable std::condition_variable left_;  // a subscriber left
  int subscribers_ = 0;                   // guarded by mu_
  std::atomic<bool> stopping_{false};
};

absl::Status LearnerServerOptions::Validate() const {
  if (listen.empty() || listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("listen address '{}' is not host:port", listen));
  }
  if (max_message_bytes < 1024) return absl::InvalidArgumentError("max_message_bytes must be >= 1024");
  return absl::OkStatus();
}

LearnerServer::LearnerServer() = default;
LearnerServer::~LearnerServer() { Stop(); }

absl::StatusOr<int> LearnerServer::Start(const LearnerServerOptions& options, job::Trainer* trainer) {
  if (auto s = options.Validate(); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(mu_);
  if (server_ != nullptr) return absl::FailedPreconditionError("learner server already started");
  service_ = std::make_unique<LearnerServiceImpl>(trainer);
  absl::StatusOr<StartedServer> started =
      StartServer("learner", options.listen, options.max_message_bytes, service_.get());
  if (!started.ok()) return started.status();
  server_ = std::move(started->server);
  return started->port;
}

void LearnerServer::Stop() {
  std::lock_guard<std::mutex> lock(mu_);
  if (stopped_ || server_ == nullptr) return;
  stopped_ = true;
  service_->Stop();  // weights streams end within one wait slice
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

int LearnerServer::actors_connected() const { return service_ ? service_->subscribers() : 0; }

bool LearnerServer::WaitUntilNoSubscribers(std::chrono::steady_clock::time_point deadline) const {
  return service_ == nullptr || service_->WaitUntilNoSubscribers(deadline);
}

}  // namespace desac::rpc
