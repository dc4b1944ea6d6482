// What a training job counts while it runs, for its progress lines, metrics
// rows, checkpoints and status: the recent episodes, and the learner loop's
// rates, waits and last update.
//
// Thread-safe: actors, the learner loop and status readers share them.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <optional>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "env/rollout.h"
#include "job/train_status.h"
#include "learner/learner.h"

namespace desac::job {

using Clock = std::chrono::steady_clock;

inline double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// The episode count and the last 100 episodes.
class EpisodeWindow {
 public:
  static constexpr size_t kRecent = 100;

  // A resumed run starts from its checkpoint's count and window.
  void Restore(int64_t episodes, const std::vector<env::EpisodeRecord>& window);
  void Add(const std::vector<env::EpisodeRecord>& ended);
  // The last kRecent episodes, oldest first.
  std::vector<env::EpisodeRecord> Window() const;

  struct Recent {
    int64_t episodes = 0;                        // all of them, since the run began
    double return_mean = 0, detection_rate = 0;  // over the last kRecent
  };
  Recent Summary() const;

 private:
  mutable absl::Mutex mu_;
  std::deque<env::EpisodeRecord> recent_ ABSL_GUARDED_BY(mu_);
  int64_t episodes_ ABSL_GUARDED_BY(mu_) = 0;
};

// One actor's reports of env steps: their sum, the last one's time, and the
// steps per second over about the last `window`, from the newest sample at
// least a window old (else the oldest) to now; 0 once the last report is more
// than a window old. Samples are kept at most every `sample_every`. Not thread-safe.
class StepRate {
 public:
  StepRate(Clock::duration window, Clock::duration sample_every) : window_(window), sample_every_(sample_every) {}

  // A report that brings the sum to `total_steps`.
  void Report(Clock::time_point now, int64_t total_steps);
  double PerSecond(Clock::time_point now) const;
  int64_t steps() const { return steps_; }
  // Since the last report; 0 before any.
  double SecondsSinceReport(Clock::time_point now) const { return last_ ? Seconds(now - *last_) : 0; }

 private:
  Clock::duration window_, sample_every_;
  int64_t steps_ = 0;
  std::optional<Clock::time_point> last_;
  std::deque<std::pair<Clock::time_point, int64_t>> samples_;  // oldest first
};

// The learner loop's time: waiting for batches and updating, sampled once a
// second so the status can give rates over its last ~10 s.
class LoopStats {
 public:
  explicit LoopStats(double initial_alpha) : initial_alpha_(initial_alpha) {}

  // At the top of each loop: a rate sample when a second has passed.
  void Tick(Clock::time_point now, int64_t updates, int64_t env_steps);
  void WaitStarted(Clock::time_point now);
  void WaitEnded(Clock::time_point now);
  // An update that took `seconds`, on data `policy_lag` updates old.
  void Updated(const learner::UpdateReport& report, double policy_lag, double seconds);
  void Done();

  // The status fields this class owns: rates, losses, alpha, uncertainty,
  // data_wait_share, policy_lag, done. `updates` and `env_steps` are now's.
  void Fill(Clock::time_point now, int64_t updates, int64_t env_steps, TrainStatus* s) const;

 private:
  struct Sample {
    Clock::time_point when;
    int64_t updates = 0, env_steps = 0;
    double loop_seconds = 0, wait_seconds = 0;
  };

  const double initial_alpha_;  // the status' alpha before the first update
  mutable absl::Mutex mu_;
  learner::UpdateReport last_ ABSL_GUARDED_BY(mu_);
  std::deque<Sample> samples_ ABSL_GUARDED_BY(mu_);  // one a second over the rate window
  double loop_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  double wait_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  std::optional<Clock::time_point> waiting_since_ ABSL_GUARDED_BY(mu_);  // in Sample now
  double policy_lag_ ABSL_GUARDED_BY(mu_) = 0;
  bool done_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace desac::job
