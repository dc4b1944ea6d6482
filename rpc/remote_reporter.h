// The episodes of a remote actor: ReportEpisodes to the learner every
// report_every_ms (best effort; what does not get through goes with the next)
// and evaluation answers at once. (The progress line: rpc/actor_progress.h.)
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "actor/actor_loop.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/actor_calls.h"
#include "rpc/convert.h"
#include "rpc/limits.h"
#include "rpc/reconnect.h"
#include "rpc/remote_actor.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// Episodes kept for the learner while it is unreachable; older ones are dropped.
inline constexpr size_t kMaxUnreportedEpisodes = 100'000;

// Episode reports every report_every_ms. A call that can succeed later
// (rpc::Retryable) is retried, what it carried going with the next; one that
// cannot (a refused token, a report the learner refuses) ends the actor's run
// with its one line. Its waits end when the actor stops. Not thread-safe.
class RemoteReporter final : public actor::EpisodeReporter {
 public:
  using Clock = std::chrono::steady_clock;

  RemoteReporter(const RemoteActorOptions& o, Calls& calls, RemoteActorCounters& counters,
                 std::unique_ptr<v1::LearnerService::StubInterface> learner)
      : o_(o),
        calls_(calls),
        counters_(counters),
        stub_(std::move(learner)),
        outage_(fmt::format("actor {}", o.core.id), "learner " + o.learner + " (episode reports)") {}

  absl::Status Record(int64_t env_steps, const std::vector<env::EpisodeRecord>& ended) override {
    counters_.env_steps.fetch_add(env_steps);
    counters_.episodes.fetch_add(static_cast<int64_t>(ended.size()));
    unreported_steps_ += env_steps;
    unreported_.insert(unreported_.end(), ended.begin(), ended.end());
    const auto now = Clock::now();
    if (now < next_report_) return absl::OkStatus();
    next_report_ = now + std::chrono::milliseconds(o_.report_every_ms);
    return Report();
  }
  void Finish() override {
    if (const absl::Status s = Report(); !s.ok() && !absl::IsCancelled(s)) {
      spdlog::error("actor {}: {}", o_.core.id, std::string(s.message()));
    }
  }

  // Sent at once, retried with backoff for up to kEvaluationReportPatience
  // (the learner waits for it and gives up on its own deadline), then given up with an error line.
  absl::Status RecordEvaluation(int64_t id, const std::vector<env::EpisodeRecord>& episodes) override {
    v1::EpisodeReport report;
    ToProto(o_.core.id, /*env_steps=*/0, episodes, &report);
    report.set_evaluation_id(id);
    Backoff backoff(o_.first_backoff_ms, o_.max_backoff_ms);
    const auto give_up = Clock::now() + kEvaluationReportPatience;
    const std::string what = fmt::format("the answer to evaluation request {}", id);
    while (true) {
      const grpc::Status status = Call(report);
      if (status.ok()) {
        spdlog::info("actor {}: evaluation request {} answered ({} episodes)", o_.core.id, id, episodes.size());
        return absl::OkStatus();
      }
      if (calls_.stopping()) return absl::CancelledError("stopping");
      if (!Retryable(status)) return CallError("learner " + o_.learner, what, status, o_.security.tls.ClientOn());
      if (Clock::now() >= give_up) {
        spdlog::error("actor {}: {} did not reach learner {} in {} s: {}", o_.core.id, what, o_.learner,
                      kEvaluationReportPatience.count(), status.error_message());
        return absl::OkStatus();
      }
      if (!calls_.Wait(backoff.Next())) return absl::CancelledError("stopping");
    }
  }

 private:
  // One ReportEpisodes call under the unary deadline, cancelled if the actor stops.
  grpc::Status Call(const v1::EpisodeReport& report) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kUnaryCallDeadline);
    if (!calls_.Open(&context)) return grpc::Status(grpc::StatusCode::CANCELLED, "stopping");
    v1::ReportSummary summary;
    const grpc::Status status = stub_->ReportEpisodes(&context, report, &summary);
    calls_.Close(&context);
    return status;
  }

  // What the learner does not get now goes with the next report; a refusal ends the run.
  absl::Status Report() {
    if (unreported_steps_ == 0 && unreported_.empty()) return absl::OkStatus();
    v1::EpisodeReport report;
    ToProto(o_.core.id, unreported_steps_, unreported_, &report);
    const grpc::Status status = Call(report);
    if (status.ok()) {
      outage_.Succeeded();
      unreported_steps_ = 0;
      unreported_.clear();
      return absl::OkStatus();
    }
    if (calls_.stopping()) return absl::CancelledError("stopping");
    if (!Retryable(status)) {
      return CallError(
          "learner " + o_.learner,
          fmt::format("an episode report ({} env steps, {} episodes)", unreported_steps_, unreported_.size()), status,
          o_.security.tls.ClientOn());
    }
    outage_.Failed(status, o_.report_every_ms);  // retried with the next report
    if (unreported_.size() > kMaxUnreportedEpisodes) {
      unreported_.erase(unreported_.begin(), unreported_.end() - kMaxUnreportedEpisodes);
    }
    return absl::OkStatus();
  }

  const RemoteActorOptions& o_;
  Calls& calls_;
  RemoteActorCounters& counters_;
  const std::unique_ptr<v1::LearnerService::StubInterface> stub_;
  OutageLog outage_;
  int64_t unreported_steps_ = 0;
  std::vector<env::EpisodeRecord> unreported_;
  Clock::time_point next_report_ = Clock::now();
};

}  // namespace desac::rpc
