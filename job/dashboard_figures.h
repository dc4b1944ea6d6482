// The dashboard's pictures of a radar run (rpc/dashboard.h's figure
// provider): Figure 1's flight paths and Figure 2's u_e / u_a maps of the
// run's newest checkpoint, as JSON for the page to draw. Each is computed
// once per checkpoint written (every checkpoint_every updates), when asked.
// Thread-safe.
#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace desac::job {

class DashboardFigures {
 public:
  // A figure's JSON from a checkpoint (the checkpoint's path, the figure's name).
  using Compute = std::function<absl::StatusOr<std::string>(const std::string&, const std::string&)>;

  DashboardFigures();  // the figures below, from the checkpoint's networks
  explicit DashboardFigures(Compute compute);

  // "trajectories": {"radar": {x, y, detection_scale}, "start": {x, y},
  // "headings": [degrees], "paths": [[x0, y0, x1, y1, ...], ...]}, the
  // deterministic policy from the start, one path per heading, radar off so
  // whole paths show (as `desac plot trajectories`); "uncertainty": {"xs",
  // "ys", "epistemic", "aleatoric" (row by row in y)} at heading due west (as
  // `desac plot uncertainty`). NotFound before the run's first checkpoint,
  // InvalidArgument for another figure or environment, FailedPrecondition
  // for uncertainty without quantile critics (SAC). One figure is computed
  // at a time (each takes a core for a while); a figure already computed for
  // the newest checkpoint is answered at once, also while another computes.
  absl::StatusOr<std::string> Get(const std::string& run_dir, const std::string& figure);

 private:
  struct Computed {
    std::filesystem::file_time_type checkpoint_written;
    std::string json;
  };
  using Key = std::pair<std::string, std::string>;  // run folder, figure
  // The cached figure of this checkpoint write, if there is one.
  std::optional<std::string> Cached(const Key& key, std::filesystem::file_time_type written);

  const Compute compute_;
  absl::Mutex computing_;  // held across a computation: one at a time
  absl::Mutex mu_;         // held only to read or write the cache
  std::map<Key, Computed> computed_ ABSL_GUARDED_BY(mu_);
};

}  // namespace desac::job
