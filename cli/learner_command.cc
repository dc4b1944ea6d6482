// `desac learner`: the learner of the distributed service. Batches come from a
// replay server; policy publications go to subscribed actors.
#include <chrono>
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "cli/dashboard_flag.h"
#include "cli/metrics_flag.h"
#include "cli/security_flags.h"
#include "cli/signals.h"
#include "cli/training_flags.h"
#include "fmt/format.h"
#include "job/dashboard_figures.h"
#include "job/trainer.h"
#include "rpc/learner_service.h"
#include "rpc/limits.h"
#include "rpc/remote_sampler.h"
#include "spdlog/spdlog.h"

namespace desac::cli {
namespace {

struct LearnerFlags {
  TrainingFlags training;
  rpc::LearnerServerOptions server;
  std::string replay = "127.0.0.1:50051";
  int prefetch = 4;
  std::string metrics_listen;
  std::string dashboard_listen;
  int stopped_exit_code = kExitOk;
  SecurityFlags security;
};

int Run(LearnerFlags& f) {
  absl::StatusOr<rpc::ServerSecurity> security = ServerSecurityOf(f.security);
  if (!security.ok()) return ReportError("learner", security.status());
  f.server.security = *security;
  StopTarget<job::Trainer> running;
  StopTarget<rpc::RemoteSampler> contacting;
  StopOnSignal stop_on_signal([&] {
    running.With([](job::Trainer& t) { t.Stop(); });
    contacting.With([](rpc::RemoteSampler& s) { s.Close(); });
  });
  const TrainingFlags training = ResolveResume(f.training);
  const bool resume = !training.resume.empty();
  absl::StatusOr<job::TrainOptions> built = RunOptions(training, [](job::TrainOptions* o) {
    o->actor_threads = 0;  // the actors are other processes
  });
  if (!built.ok()) return ReportError("learner", built.status());
  const std::string out = OutputDirectory(training, *built);
  // What the trainer will run with: the checkpoint's options when resuming.
  absl::StatusOr<job::TrainOptions> run = job::Trainer::RunOptions(*built, out, resume, /*remote=*/true);
  if (!run.ok()) return ReportError("learner", run.status());
  if (training.print_config) {
    PrintConfig(*run);
    return kExitOk;
  }
  if (auto s = f.server.Validate(); !s.ok()) return ReportError("learner", s);
  rpc::RemoteSamplerOptions sampler_options;
  sampler_options.replay = f.replay;
  sampler_options.security = {security->token, security->tls};  // one identity for the whole service
  sampler_options.prefetch = f.prefetch;
  sampler_options.batch_size = run->learner.batch_size;
  absl::StatusOr<std::unique_ptr<rpc::RemoteSampler>> sampler = rpc::RemoteSampler::Create(sampler_options);
  if (!sampler.ok()) return ReportError("learner", sampler.status());
  // Nothing is written before the replay has answered: a refused token leaves
  // no run directory that would block the rerun with the right one.
  contacting.Set(sampler->get());
  if (stop_on_signal.signal() != 0) (*sampler)->Close();
  const absl::Status contact = (*sampler)->AwaitContact();
  contacting.Clear();
  if (absl::IsCancelled(contact)) {
    spdlog::info("desac learner: stopped by signal before the replay answered; nothing written");
    return f.stopped_exit_code;
  }
  if (!contact.ok()) return ReportError("learner", contact);
  absl::StatusOr<std::unique_ptr<job::Trainer>> trainer =
      job::Trainer::Create(*built, out, resume, std::move(*sampler));
  if (!trainer.ok()) return ReportError("learner", trainer.status());
  std::unique_ptr<rpc::LearnerServer> server;
  // After the server, so that it stops serving scrapes before the server goes.
  absl::StatusOr<std::unique_ptr<rpc::Metrics>> metrics = StartMetrics("learner", f.metrics_listen);
  if (!metrics.ok()) return ReportError("learner", metrics.status());
  if (*metrics != nullptr) f.server.metrics = (*metrics)->server_metrics();
  absl::StatusOr<std::unique_ptr<rpc::LearnerServer>> built_server =
      rpc::LearnerServer::BuildAndStart(f.server, trainer->get());
  if (!built_server.ok()) return ReportError("learner", built_server.status());
  server = std::move(*built_server);
  if (*metrics != nullptr) (*metrics)->ExposeLearner([s = server.get()] { return s->Status(); });
  rpc::DashboardOptions dashboard_options;
  dashboard_options.listen = f.dashboard_listen;
  job::DashboardFigures figures;
  dashboard_options.figures = [&figures](const std::string& dir, const std::string& figure) {
    return figures.Get(dir, figure);
  };
  dashboard_options.security = f.server.security;
  job::Trainer* t = trainer->get();
  absl::StatusOr<std::unique_ptr<rpc::Dashboard>> dashboard =
      StartDashboard("learner", dashboard_options,
                     rpc::LiveRun{out, [s = server.get()] { return s->Status(); }, [t] { return t->ReplayInfo(); },
                                  [t] { return t->Actors(); }});
  if (!dashboard.ok()) return ReportError("learner", dashboard.status());
  const int port = server->port();
  const job::TrainOptions& o = (*trainer)->options();
  spdlog::info("desac learner: listening on {}:{}; {}, batches from replay {}, writing {}{}",
               f.server.listen.substr(0, f.server.listen.rfind(':')), port, RunSummary(o), f.replay, out,
               resume ? " (resumed)" : "");
  running.Set(trainer->get());
  if (stop_on_signal.signal() != 0) (*trainer)->Stop();
  const absl::Status status = (*trainer)->Run(PrintProgress, PrintEvaluation);
  running.Clear();
  // Let subscribed actors read the final publication before the server goes.
  if (stop_on_signal.signal() == 0) {
    (void)server->WaitUntilNoSubscribers(std::chrono::steady_clock::now() + rpc::kFinalPublicationWait);
  }
  server->Stop();
  if (!status.ok()) return ReportError("learner", status);
  spdlog::info("desac learner: {}; {}/checkpoint.pt", stop_on_signal.signal() != 0 ? "stopped by signal" : "done", out);
  return stop_on_signal.signal() != 0 ? f.stopped_exit_code : kExitOk;
}

}  // namespace

Subcommand AddLearnerCommand(CLI::App& parent) {
  auto f = std::make_shared<LearnerFlags>();
  f->server.listen = "127.0.0.1:50052";
  CLI::App* app = parent.add_subcommand("learner",
                                        "Serve the learner (LearnerService): train on batches from "
                                        "a replay server, push weights to actors");
  AddTrainingFlags(app, &f->training, /*embedded=*/false);
  app->add_option("--listen", f->server.listen, "host:port to bind (port 0 picks a free one)")->capture_default_str();
  app->add_option("--replay", f->replay, "host:port of the replay server")->capture_default_str();
  app->add_option("--prefetch", f->prefetch, "Batches sampled ahead of the update loop")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app->add_option("--max-message-bytes", f->server.max_message_bytes,
                  "Largest gRPC message (weights, episode reports); at least twice the policy's weights")
      ->check(CLI::Range(1024, 1 << 30))
      ->capture_default_str();
  app->add_option("--max-calls", f->server.max_calls,
                  "Weights streams held open at once (about one per actor); beyond it RESOURCE_EXHAUSTED")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  app->add_option("--keepalive-ms", f->server.keepalive_ms,
                  "Ping connections idle this long; drop one silent as long again (a vanished actor)")
      ->check(CLI::Range(100, 3'600'000))
      ->capture_default_str();
  AddServerSecurityFlags(app, &f->security);
  AddMetricsFlag(app, &f->metrics_listen);
  AddDashboardFlag(app, &f->dashboard_listen);
  app->add_option("--stopped-exit-code", f->stopped_exit_code,
                  "Exit code when a signal stops the run before it is done (after the final checkpoint); the "
                  "Kubernetes Job sets 75 so that a learner evicted mid-run is started again, and resumes")
      ->check(CLI::Range(0, 125))
      ->capture_default_str();
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
