// The training dashboard: one page (compiled in, nothing from the internet)
// and the JSON endpoints behind it, over plain HTTP (rpc/http_server.h).
// docs/METRICS.md documents the endpoints:
//   GET /                                the page
//   GET /api/runs                        the live run (if any) and the finished ones
//   GET /api/status?run=NAME             the live run's status fields (desac status --json's), its replay's and actors'
//   GET /api/metrics?run=NAME&after=N&max_points=M
//                                        metrics.jsonl rows N.. (downsampled to about M)
//   GET /api/figures/eval?run=NAME       the run's eval.json
//   GET /api/figures/trajectories?run=NAME, /api/figures/uncertainty?run=NAME
//                                        Figure 1's and 2's data of its newest checkpoint
// Beyond loopback it needs the token, as the RPCs do: every request carries
// "Authorization: Bearer TOKEN" or "?token=TOKEN". Thread-safe.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "job/train_status.h"
#include "replay/batch_source.h"
#include "rpc/auth.h"

namespace desac::rpc {

// The run a command is training.
struct LiveRun {
  std::string dir;  // its output folder (metrics.jsonl, eval.json); its name is the folder's
  std::function<job::TrainStatus()> status;
  std::function<replay::ReplayInfo()> replay;               // the replay it samples from; null: none to show
  std::function<std::vector<job::ActorActivity>()> actors;  // the actors feeding it; null: none to show
};

struct DashboardOptions {
  std::string listen = "127.0.0.1:0";
  ServerSecurity security;  // its token (and `insecure`) decide who may look
  // Finished runs to choose from: every folder under it with a metrics.jsonl.
  std::string runs_dir;
  // A figure of a run's folder as JSON (job::DashboardFigures::Get: the
  // learner libraries are above this one); null: none.
  std::function<absl::StatusOr<std::string>(const std::string& run_dir, const std::string& figure)> figures;
};

// Rows of a metrics.jsonl from `after` on, as the page gets them: all when
// they are at most max_points, else every stride-th training row and every
// evaluation row ("kind": "eval"), and the last row always.
struct MetricsPage {
  int64_t total = 0;   // rows in the file; the next call's `after`
  int64_t stride = 1;  // of the training rows kept
  std::string rows;    // a JSON array of the kept rows, as the file has them
};
absl::StatusOr<MetricsPage> ReadMetricsPage(const std::string& metrics_jsonl, int64_t after, int64_t max_points);

class Dashboard {
 public:
  // Serves `live` (if any) and options.runs_dir's runs. InvalidArgument or
  // Unavailable for an address it cannot bind, FailedPrecondition beyond
  // loopback without a token, InvalidArgument for a runs_dir that is not a folder.
  static absl::StatusOr<std::unique_ptr<Dashboard>> Start(const DashboardOptions& options, std::optional<LiveRun> live);
  ~Dashboard();  // stops serving first: no request reads `live` once it returns
  Dashboard(const Dashboard&) = delete;
  Dashboard& operator=(const Dashboard&) = delete;

  int port() const;

 private:
  struct Impl;
  explicit Dashboard(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The page itself (rpc/dashboard_page.html, compiled in).
extern const char kDashboardPage[];

}  // namespace desac::rpc
