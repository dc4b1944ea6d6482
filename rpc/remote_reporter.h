// The episodes of a remote actor: ReportEpisodes to the learner every
// report_every_ms (best effort; what does not get through goes with the next)
// and evaluation answers at once. (The progress line: rpc/actor_progress.h.)
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <thread>
#include <vector>

#include "actor/actor_loop.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/convert.h"
#include "rpc/limits.h"
#include "rpc/reconnect.h"
#include "rpc/remote_actor.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// Episodes kept for the learner while it is unreachable; older ones are dropped.
inline constexpr size_t kMaxUnreportedEpisodes = 100'000;

// Episode reports every report_every_ms. Not thread-safe.
class RemoteReporter final : public actor::EpisodeReporter {
 public:
  using Clock = std::chrono::steady_clock;

  RemoteReporter(const RemoteActorOptions& o, RemoteActorCounters& counters,
                 std::unique_ptr<v1::LearnerService::StubInterface> learner)
      : o_(o),
        counters_(counters),
        stub_(std::move(learner)),
        outage_(fmt::format("actor {}", o.core.id), "learner " + o.learner + " (episode reports)") {}

  void Record(int64_t env_steps, const std::vector<env::EpisodeRecord>& ended) override {
    counters_.env_steps.fetch_add(env_steps);
    counters_.episodes.fetch_add(static_cast<int64_t>(ended.size()));
    unreported_steps_ += env_steps;
    unreported_.insert(unreported_.end(), ended.begin(), ended.end());
    const auto now = Clock::now();
    if (now >= next_report_) {
      Report();
      next_report_ = now + std::chrono::milliseconds(o_.report_every_ms);
    }
  }
  void Finish() override { Report(); }

  // Sent at once, retried with backoff for up to kEvaluationReportPatience:
  // the learner waits for it (and gives up on its own deadline).
  void RecordEvaluation(int64_t id, const std::vector<env::EpisodeRecord>& episodes) override {
    v1::EpisodeReport report;
    ToProto(o_.core.id, /*env_steps=*/0, episodes, &report);
    report.set_evaluation_id(id);
    Backoff backoff(o_.first_backoff_ms, o_.max_backoff_ms);
    const auto give_up = Clock::now() + kEvaluationReportPatience;
    while (true) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + kUnaryCallDeadline);
      v1::ReportSummary summary;
      const grpc::Status status = stub_->ReportEpisodes(&context, report, &summary);
      if (status.ok()) {
        spdlog::info("actor {}: evaluation request {} answered ({} episodes)", o_.core.id, id, episodes.size());
        return;
      }
      if (!Retryable(status) || Clock::now() >= give_up) {
        spdlog::error("actor {}: the answer to evaluation request {} did not reach learner {}: {}", o_.core.id, id,
                      o_.learner, status.error_message());
        return;
      }
      std::this_thread::sleep_for(backoff.Next());
    }
  }

 private:
  // Best effort: what the learner does not get now goes with the next report.
  void Report() {
    if (unreported_steps_ == 0 && unreported_.empty()) return;
    v1::EpisodeReport report;
    ToProto(o_.core.id, unreported_steps_, unreported_, &report);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kUnaryCallDeadline);
    v1::ReportSummary summary;
    const grpc::Status status = stub_->ReportEpisodes(&context, report, &summary);
    if (status.ok() || status.error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
      if (!status.ok()) {
        spdlog::error("actor {}: learner refused an episode report: {}", o_.core.id, status.error_message());
      }
      outage_.Succeeded();
      unreported_steps_ = 0;
      unreported_.clear();
      return;
    }
    outage_.Failed(status, o_.report_every_ms);  // retried with the next report
    if (unreported_.size() > kMaxUnreportedEpisodes) {
      unreported_.erase(unreported_.begin(), unreported_.end() - kMaxUnreportedEpisodes);
    }
  }

  const RemoteActorOptions& o_;
  RemoteActorCounters& counters_;
  const std::unique_ptr<v1::LearnerService::StubInterface> stub_;
  OutageLog outage_;
  int64_t unreported_steps_ = 0;
  std::vector<env::EpisodeRecord> unreported_;
  Clock::time_point next_report_ = Clock::now();
};

}  // namespace desac::rpc
