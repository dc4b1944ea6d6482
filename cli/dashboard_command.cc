// `desac dashboard`: the dashboard of finished runs (every folder under
// --runs with a metrics.jsonl), side by side in its run selector.
#include <memory>
#include <string>

#include "absl/synchronization/notification.h"
#include "cli/command.h"
#include "cli/dashboard_flag.h"
#include "cli/security_flags.h"
#include "cli/signals.h"
#include "job/dashboard_figures.h"
#include "rpc/auth.h"

namespace desac::cli {
namespace {

struct DashboardFlags {
  rpc::DashboardOptions options;
  std::string token_file;
  bool insecure = false;
};

int Run(DashboardFlags f) {
  absl::Notification stopped;
  StopOnSignal stop_on_signal([&] { stopped.Notify(); });  // first, before any thread exists
  absl::StatusOr<std::string> token = rpc::LoadToken(f.token_file);
  if (!token.ok()) return ReportError("dashboard", token.status());
  f.options.security.token = *token;
  f.options.security.insecure = f.insecure;
  job::DashboardFigures figures;
  f.options.figures = [&figures](const std::string& dir, const std::string& figure) {
    return figures.Get(dir, figure);
  };
  absl::StatusOr<std::unique_ptr<rpc::Dashboard>> dashboard = StartDashboard("dashboard", f.options, std::nullopt);
  if (!dashboard.ok()) return ReportError("dashboard", dashboard.status());
  stopped.WaitForNotification();
  spdlog::info("desac dashboard: stopped by signal {}", stop_on_signal.signal());
  return kExitOk;
}

}  // namespace

Subcommand AddDashboardCommand(CLI::App& parent) {
  auto f = std::make_shared<DashboardFlags>();
  f->options.listen = "127.0.0.1:8080";
  CLI::App* app = parent.add_subcommand(
      "dashboard", "Serve the training dashboard for finished runs (seeds of a study side by side)");
  app->add_option("--runs", f->options.runs_dir, "Folder whose subfolders are runs (each with a metrics.jsonl)")
      ->required()
      ->check(CLI::ExistingDirectory);
  app->add_option("--listen", f->options.listen, "host:port to serve on (port 0 picks a free one)")
      ->capture_default_str();
  app->add_option("--token-file", f->token_file,
                  "File holding the token every request must carry (default: the DESAC_TOKEN environment "
                  "variable; neither: none, and loopback only)");
  app->add_flag("--insecure", f->insecure, "Allow listening beyond loopback without a token");
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
