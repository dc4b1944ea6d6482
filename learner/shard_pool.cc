#include "learner/shard_pool.h"

namespace desac::learner {

ShardPool::ShardPool(int workers, std::function<void()> thread_init) {
  for (int w = 0; w < workers; ++w) threads_.emplace_back(&ShardPool::Loop, this, w, thread_init);
}

ShardPool::~ShardPool() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  for (std::thread& t : threads_) t.join();
}

void ShardPool::Run(const std::function<void(int)>& job) {
  absl::MutexLock lock(&mu_);
  job_ = &job;
  pending_ = workers();
  error_ = nullptr;
  ++generation_;
  const auto all_done = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return pending_ == 0; };
  mu_.Await(absl::Condition(&all_done));
  job_ = nullptr;
  if (error_) std::rethrow_exception(error_);
}

void ShardPool::Loop(int worker, const std::function<void()>& thread_init) {
  if (thread_init) thread_init();
  int64_t seen = 0;
  while (true) {
    const std::function<void(int)>* job;
    {
      absl::MutexLock lock(&mu_);
      const auto news = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stopping_ || generation_ != seen; };
      mu_.Await(absl::Condition(&news));
      if (stopping_) return;
      seen = generation_;
      job = job_;
    }
    std::exception_ptr error;
    try {
      (*job)(worker);
    } catch (...) {
      error = std::current_exception();
    }
    absl::MutexLock lock(&mu_);
    if (error && !error_) error_ = error;
    --pending_;
  }
}

}  // namespace desac::learner
