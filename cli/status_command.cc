// `desac status`: what a learner is doing, as a summary or as JSON.
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "job/trainer.h"
#include "rpc/convert.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct StatusFlags {
  std::string learner = "127.0.0.1:50052";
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

int Run(const StatusFlags& f) {
  auto stub = v1::LearnerService::NewStub(grpc::CreateChannel(f.learner, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(f.timeout_ms));
  v1::Status status;
  const grpc::Status rpc = stub->GetStatus(&context, v1::StatusRequest{}, &status);
  if (!rpc.ok()) {
    std::cerr << fmt::format("desac status: error: learner {} did not answer GetStatus ({}: {})\n", f.learner,
                             static_cast<int>(rpc.error_code()), rpc.error_message());
    return kExitFailure;
  }
  const job::TrainStatus s = rpc::FromProto(status);
  if (f.json) {
    std::cout << nlohmann::json(s).dump(2) << "\n";
  } else {
    PrintSummary(f.learner, s);
  }
  return kExitOk;
}

}  // namespace

Subcommand AddStatusCommand(CLI::App& parent) {
  auto f = std::make_shared<StatusFlags>();
  CLI::App* app = parent.add_subcommand("status", "Ask a learner what it is doing (LearnerService.GetStatus)");
  app->add_option("--learner", f->learner, "host:port of the learner")->capture_default_str();
  app->add_flag("--json", f->json, "The status as JSON (ARCHITECTURE.md's keys)");
  app->add_option("--timeout-ms", f->timeout_ms, "How long to wait for the answer")
      ->check(CLI::Range(1, 3'600'000))
      ->capture_default_str();
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
