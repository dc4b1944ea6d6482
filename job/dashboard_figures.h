// The dashboard's pictures of a radar run (rpc/dashboard.h's figure
// provider): Figure 1's flight paths and Figure 2's u_e / u_a maps of the
// run's newest checkpoint, as JSON for the page to draw. Each is computed
// once per checkpoint written (every checkpoint_every updates), when asked.
// Thread-safe.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace desac::job {

class DashboardFigures {
 public:
  // "trajectories": {"radar": {x, y, detection_scale}, "start": {x, y},
  // "headings": [degrees], "paths": [[x0, y0, x1, y1, ...], ...]}, the
  // deterministic policy from the start, one path per heading, radar off so
  // whole paths show (as `desac plot trajectories`); "uncertainty": {"xs",
  // "ys", "epistemic", "aleatoric" (row by row in y)} at heading due west (as
  // `desac plot uncertainty`). NotFound before the run's first checkpoint,
  // InvalidArgument for another figure or environment, FailedPrecondition
  // for uncertainty without quantile critics (SAC).
  absl::StatusOr<std::string> Get(const std::string& run_dir, const std::string& figure);

 private:
  struct Computed {
    std::filesystem::file_time_type checkpoint_written;
    std::string json;
  };
  absl::Mutex mu_;  // held while computing: one figure at a time
  std::map<std::pair<std::string, std::string>, Computed> computed_ ABSL_GUARDED_BY(mu_);
};

}  // namespace desac::job
