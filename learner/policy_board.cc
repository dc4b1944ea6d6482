#include "learner/policy_board.h"

namespace desac::learner {

void PolicyBoard::Publish(PolicyPublication publication) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    publication.serial = latest_.serial + 1;
    latest_ = std::move(publication);
    serial_.store(latest_.serial);
  }
  changed_.notify_all();
}

PolicyPublication PolicyBoard::Latest() const {
  std::lock_guard<std::mutex> lock(mu_);
  return latest_;
}

bool PolicyBoard::WaitNewer(int64_t have_serial, std::chrono::steady_clock::time_point deadline,
                            PolicyPublication* out) const {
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

}  // namespace desac::learner
