#include "job/policy_board.h"

namespace desac::job {

void PolicyBoard::PublishLocked(actor::Policy policy) {
  policy.serial = latest_.serial + 1;
  if (warmup_over_) policy.random_actions = false;
  latest_ = std::move(policy);
  serial_.store(latest_.serial);
}

void PolicyBoard::Publish(actor::Policy policy) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    PublishLocked(std::move(policy));
  }
  changed_.notify_all();
}

void PolicyBoard::EndWarmup() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (warmup_over_) return;
    warmup_over_ = true;
    if (latest_.serial == 0 || !latest_.random_actions) return;
    PublishLocked(latest_);
  }
  changed_.notify_all();
}

actor::Policy PolicyBoard::Latest() const {
  std::lock_guard<std::mutex> lock(mu_);
  return latest_;
}

bool PolicyBoard::WaitNewer(int64_t have_serial, std::chrono::steady_clock::time_point deadline,
                            actor::Policy* out) const {
  std::unique_lock<std::mutex> lock(mu_);
  changed_.wait_until(lock, deadline, [&] { return closed_ || latest_.serial > have_serial; });
  if (closed_ || latest_.serial <= have_serial) return false;
  *out = latest_;
  return true;
}

void PolicyBoard::Close() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    closed_ = true;
  }
  changed_.notify_all();
}

bool PolicyBoard::closed() const {
  std::lock_guard<std::mutex> lock(mu_);
  return closed_;
}

}  // namespace desac::job
