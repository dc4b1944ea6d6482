// `desac train`: the embedded training job, everything in one process.
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "cli/dashboard_flag.h"
#include "cli/metrics_flag.h"
#include "cli/signals.h"
#include "cli/training_flags.h"
#include "fmt/format.h"
#include "job/dashboard_figures.h"
#include "job/trainer.h"
#include "spdlog/spdlog.h"

namespace desac::cli {
namespace {

struct TrainFlags {
  TrainingFlags training;
  std::string metrics_listen;
  std::string dashboard_listen;
};

int Run(const TrainFlags& f) {
  // First, before any thread exists, so that every thread blocks the signals.
  StopTarget<job::Trainer> running;
  StopOnSignal stop_on_signal([&] { running.With([](job::Trainer& t) { t.Stop(); }); });
  const TrainingFlags training = ResolveResume(f.training);
  const bool resume = !training.resume.empty();
  absl::StatusOr<job::TrainOptions> options = RunOptions(training, [](job::TrainOptions*) {});
  if (!options.ok()) return ReportError("train", options.status());
  const std::string out = OutputDirectory(training, *options);
  if (training.print_config) {
    absl::StatusOr<job::TrainOptions> run = job::Trainer::RunOptions(*options, out, resume, /*remote=*/false);
    if (!run.ok()) return ReportError("train", run.status());
    PrintConfig(*run);
    return kExitOk;
  }
  absl::StatusOr<std::unique_ptr<job::Trainer>> trainer = job::Trainer::Create(*options, out, resume);
  if (!trainer.ok()) return ReportError("train", trainer.status());
  absl::StatusOr<std::unique_ptr<rpc::Metrics>> metrics = StartMetrics("train", f.metrics_listen);
  if (!metrics.ok()) return ReportError("train", metrics.status());
  if (*metrics != nullptr) (*metrics)->ExposeLearner([t = trainer->get()] { return t->Status(); });
  // Beyond loopback only with DESAC_TOKEN's token (the embedded job has no other).
  rpc::DashboardOptions dashboard_options;
  dashboard_options.listen = f.dashboard_listen;
  job::DashboardFigures figures;
  dashboard_options.figures = [&figures](const std::string& dir, const std::string& figure) {
    return figures.Get(dir, figure);
  };
  if (!f.dashboard_listen.empty()) {
    absl::StatusOr<std::string> token = rpc::LoadToken("");
    if (!token.ok()) return ReportError("train", token.status());
    dashboard_options.security.token = *token;
  }
  job::Trainer* t = trainer->get();
  absl::StatusOr<std::unique_ptr<rpc::Dashboard>> dashboard = StartDashboard(
      "train", dashboard_options,
      rpc::LiveRun{out, [t] { return t->Status(); }, [t] { return t->ReplayInfo(); }, [t] { return t->Actors(); }});
  if (!dashboard.ok()) return ReportError("train", dashboard.status());
  const job::TrainOptions& o = (*trainer)->options();
  spdlog::info("desac train: {}, {} actor thread(s) x {} envs, writing {}{}", RunSummary(o), o.actor_threads,
               o.envs_per_actor, out, resume ? " (resumed)" : "");
  running.Set(trainer->get());
  if (stop_on_signal.signal() != 0) (*trainer)->Stop();  // arrived while setting up
  const absl::Status status = (*trainer)->Run(PrintProgress, PrintEvaluation);
  running.Clear();
  if (!status.ok()) return ReportError("train", status);
  if (stop_on_signal.signal() != 0) {
    spdlog::info(
        "desac train: stopped by signal {}; checkpoint in {}/checkpoint.pt, "
        "continue with --resume {}",
        stop_on_signal.signal(), out, out);
  } else {
    spdlog::info("desac train: done; {}/checkpoint.pt, metrics.jsonl, eval.json", out);
  }
  return kExitOk;
}

}  // namespace

Subcommand AddTrainCommand(CLI::App& parent) {
  auto f = std::make_shared<TrainFlags>();
  CLI::App* app = parent.add_subcommand(
      "train", "Train SAC or DESAC in one process: actor threads, in-process replay, the learner");
  AddTrainingFlags(app, &f->training, /*embedded=*/true);
  AddMetricsFlag(app, &f->metrics_listen);
  AddDashboardFlag(app, &f->dashboard_listen);
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
