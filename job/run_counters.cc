#include "job/run_counters.h"

#include <algorithm>

namespace desac::job {
namespace {

constexpr auto kRateWindow = std::chrono::seconds(10);  // of the status' rates

}  // namespace

void EpisodeWindow::Restore(int64_t episodes, const std::vector<env::EpisodeRecord>& window) {
  absl::MutexLock lock(&mu_);
  episodes_ = episodes;
  const size_t keep = std::min(window.size(), kRecent);
  recent_.assign(window.end() - static_cast<ptrdiff_t>(keep), window.end());
}

std::vector<env::EpisodeRecord> EpisodeWindow::Window() const {
  absl::MutexLock lock(&mu_);
  return {recent_.begin(), recent_.end()};
}

void EpisodeWindow::Add(const std::vector<env::EpisodeRecord>& ended) {
  absl::MutexLock lock(&mu_);
  for (const env::EpisodeRecord& e : ended) {
    recent_.push_back(e);
    if (recent_.size() > kRecent) recent_.pop_front();
    ++episodes_;
  }
}

EpisodeWindow::Recent EpisodeWindow::Summary() const {
  absl::MutexLock lock(&mu_);
  Recent r;
  r.episodes = episodes_;
  if (recent_.empty()) return r;
  double returns = 0, detected = 0;
  for (const env::EpisodeRecord& e : recent_) {
    returns += e.episode_return;
    detected += e.outcome == env::Outcome::kDetected;
  }
  r.return_mean = returns / recent_.size();
  r.detection_rate = detected / recent_.size();
  return r;
}

void LoopStats::Tick(Clock::time_point now, int64_t updates, int64_t env_steps) {
  absl::MutexLock lock(&mu_);
  if (!samples_.empty() && now - samples_.back().when < std::chrono::seconds(1)) return;
  samples_.push_back({now, updates, env_steps, loop_seconds_, wait_seconds_});
  while (samples_.size() > 2 && now - samples_.front().when > kRateWindow) samples_.pop_front();
}

void LoopStats::WaitStarted(Clock::time_point now) {
  absl::MutexLock lock(&mu_);
  waiting_since_ = now;
}

void LoopStats::WaitEnded(Clock::time_point now) {
  absl::MutexLock lock(&mu_);
  if (!waiting_since_) return;
  const double waited = Seconds(now - *waiting_since_);
  wait_seconds_ += waited;
  loop_seconds_ += waited;
  waiting_since_.reset();
}

void LoopStats::Updated(const learner::UpdateReport& report, double policy_lag, double seconds) {
  absl::MutexLock lock(&mu_);
  last_ = report;
  policy_lag_ = policy_lag;
  loop_seconds_ += seconds;
}

void LoopStats::Done() {
  absl::MutexLock lock(&mu_);
  done_ = true;
}

void LoopStats::Fill(Clock::time_point now, int64_t updates, int64_t env_steps, TrainStatus* s) const {
  absl::MutexLock lock(&mu_);
  s->alpha = last_.update > 0 ? last_.alpha : initial_alpha_;
  s->critic_loss = last_.critic_loss;
  s->actor_loss = last_.actor_loss;
  s->epistemic_mean = last_.epistemic_mean;
  s->aleatoric_mean = last_.aleatoric_mean;
  if (samples_.size() >= 2) {
    const Sample& a = samples_.front();
    const double dt = Seconds(now - a.when);
    s->updates_per_second = (updates - a.updates) / dt;
    s->env_steps_per_second = (env_steps - a.env_steps) / dt;
  }
  // A wait still going on counts as far as it has come.
  const double waiting = waiting_since_ ? Seconds(now - *waiting_since_) : 0.0;
  const Sample since = samples_.empty() ? Sample{} : samples_.front();
  const double looped = loop_seconds_ + waiting - since.loop_seconds;
  s->data_wait_share = looped > 0 ? (wait_seconds_ + waiting - since.wait_seconds) / looped : 0.0;
  s->policy_lag = policy_lag_;
  s->done = done_;
}

void StepRate::Report(Clock::time_point now, int64_t total_steps) {
  steps_ = total_steps;
  last_ = now;
  if (samples_.empty() || now - samples_.back().first >= sample_every_) samples_.emplace_back(now, total_steps);
  // One sample at least a window old stays: the rate's start.
  while (samples_.size() > 1 && now - samples_[1].first >= window_) samples_.pop_front();
}

double StepRate::PerSecond(Clock::time_point now) const {
  if (!last_ || now - *last_ > window_) return 0;
  auto start = samples_.begin();
  for (auto s = samples_.begin(); s != samples_.end() && now - s->first >= window_; ++s) start = s;
  const double span = Seconds(now - start->first);
  return span > 0 ? (steps_ - start->second) / span : 0;
}

}  // namespace desac::job
