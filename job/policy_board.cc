#include "job/policy_board.h"

namespace desac::job {

void PolicyBoard::PublishLocked(actor::Policy policy) {
  policy.serial = latest_.serial + 1;
  if (warmup_over_) policy.random_actions = false;
  latest_ = std::move(policy);
  history_.push_back(latest_);
  if (history_.size() > kHistory) history_.pop_front();
  serial_.store(latest_.serial);
}

void PolicyBoard::Publish(actor::Policy policy) {
  {
    absl::MutexLock lock(&mu_);
    PublishLocked(std::move(policy));
  }
  Notify();
}

void PolicyBoard::EndWarmup() {
  {
    absl::MutexLock lock(&mu_);
    if (warmup_over_) return;
    warmup_over_ = true;
    if (latest_.serial == 0 || !latest_.random_actions) return;
    PublishLocked(latest_);
  }
  Notify();
}

actor::Policy PolicyBoard::Latest() const {
  absl::MutexLock lock(&mu_);
  return latest_;
}

actor::Policy PolicyBoard::LatestUpTo(int64_t version) const {
  absl::MutexLock lock(&mu_);
  if (history_.empty()) return latest_;
  for (auto p = history_.rbegin(); p != history_.rend(); ++p) {
    if (p->weights->version <= version) return *p;
  }
  return history_.front();
}

void PolicyBoard::Close() {
  {
    absl::MutexLock lock(&mu_);
    closed_ = true;
  }
  Notify();
}

bool PolicyBoard::closed() const {
  absl::MutexLock lock(&mu_);
  return closed_;
}

int64_t PolicyBoard::AddListener(std::function<void()> on_change) const {
  absl::MutexLock lock(&listeners_mu_);
  listeners_.emplace(next_listener_, std::move(on_change));
  return next_listener_++;
}

void PolicyBoard::RemoveListener(int64_t id) const {
  absl::MutexLock lock(&listeners_mu_);
  listeners_.erase(id);
}

void PolicyBoard::Notify() {
  absl::MutexLock lock(&listeners_mu_);
  for (const auto& [id, on_change] : listeners_) on_change();
}

}  // namespace desac::job
