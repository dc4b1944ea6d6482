// `desac status`: what a learner (and, with --replay, a replay server) is
// doing, as a summary or as JSON.
#include <chrono>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include "cli/command.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"
#include "rpc/clients.h"

namespace desac::cli {
namespace {

struct StatusFlags {
  std::string learner = "127.0.0.1:50052";
  std::string replay;  // empty: the learner only
  bool json = false;
  int timeout_ms = 5000;
};

void PrintSummary(const std::string& address, const job::TrainStatus& s) {
  std::cout << fmt::format(
      "learner {}: {}, up {:.0f} s{}\n"
      "  train steps  {} / {} ({:.1f}%), {:.1f} updates/s, waiting for data {:.1f}% of the time, "
      "data {:.0f} updates old\n"
      "  env steps    {}, {:.0f}/s, {} episodes\n"
      "  weights      version {}, {} actor(s) subscribed\n"
      "  replay       {} / {} transitions\n"
      "  curriculum   stage {}, detection scale {}\n"
      "  recent       return {:.2f}, detection rate {:.3f} (last 100 episodes)\n"
      "  losses       critic {:.4g}, actor {:.4g}, alpha {:.4g}\n"
      "  uncertainty  epistemic {:.4g}, aleatoric {:.4g}\n",
      address, s.algo, s.uptime_seconds, s.done ? " (done)" : "", s.train_steps, s.total_train_steps,
      s.total_train_steps > 0 ? 100.0 * s.train_steps / s.total_train_steps : 0.0, s.updates_per_second,
      100.0 * s.data_wait_share, s.policy_lag, s.env_steps, s.env_steps_per_second, s.episodes, s.weights_version,
      s.actors_connected, s.replay_size, s.replay_capacity, s.curriculum_stage, s.detection_scale,
      s.recent_return_mean, s.recent_detection_rate, s.critic_loss, s.actor_loss, s.alpha, s.epistemic_mean,
      s.aleatoric_mean);
}

nlohmann::json ReplayJson(const replay::ReplayInfo& info) {
  nlohmann::json j = nlohmann::json::object();
  replay::ForEachReplayInfoField(info, [&](const char* name, const auto& field) { j[name] = field; });
  return j;
}

void PrintReplay(const std::string& address, const replay::ReplayInfo& i) {
  std::cout << fmt::format(
      "replay {}:{}\n"
      "  size         {} / {} transitions, {} inserted, {} sampled, {} chunks refused\n"
      "  limiter      {} samples per insert, min size {}, diff {:.0f} in [{:.0f}, {:.0f}]\n"
      "  waiting now  {} insert(s), {} sample(s)\n",
      address, i.closed ? " (closing)" : "", i.size, i.capacity, i.inserted, i.sampled, i.rejected_chunks,
      i.samples_per_insert, i.min_size_to_sample, i.limiter_diff, i.limiter_min_diff, i.limiter_max_diff,
      i.blocked_inserts, i.blocked_samples);
}

int Run(const StatusFlags& f) {
  const std::chrono::milliseconds timeout(f.timeout_ms);
  const absl::StatusOr<job::TrainStatus> status = rpc::LearnerClient(f.learner).GetStatus(timeout);
  if (!status.ok()) return ReportError("status", status.status());
  std::optional<replay::ReplayInfo> info;
  if (!f.replay.empty()) {
    absl::StatusOr<replay::ReplayInfo> answer = rpc::ReplayClient(f.replay).Info(timeout);
    if (!answer.ok()) return ReportError("status", answer.status());
    info = *answer;
  }
  if (f.json) {
    nlohmann::json j = *status;
    if (info) j = {{"learner", j}, {"replay", ReplayJson(*info)}};
    std::cout << j.dump(2) << "\n";
    return kExitOk;
  }
  PrintSummary(f.learner, *status);
  if (info) PrintReplay(f.replay, *info);
  return kExitOk;
}

}  // namespace

Subcommand AddStatusCommand(CLI::App& parent) {
  auto f = std::make_shared<StatusFlags>();
  CLI::App* app = parent.add_subcommand("status", "Ask a learner what it is doing (LearnerService.GetStatus)");
  app->add_option("--learner", f->learner, "host:port of the learner")->capture_default_str();
  app->add_option("--replay", f->replay, "host:port of a replay server to ask too (ReplayService.Info)");
  app->add_flag("--json", f->json,
                "The status as JSON (ARCHITECTURE.md's keys; with --replay, {\"learner\": ..., \"replay\": ...})");
  app->add_option("--timeout-ms", f->timeout_ms, "How long to wait for the answer")
      ->check(CLI::Range(1, 3'600'000))
      ->capture_default_str();
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
