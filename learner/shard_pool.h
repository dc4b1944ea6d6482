// W persistent worker threads that run one job at a time on all of them and
// wait for every one: the barrier structure of a sharded ensemble update
// (ALGORITHM.md "Sharding the ensemble across worker threads").
//
// Thread-safe for one caller at a time: Run() must not be called concurrently.
#pragma once

#include <cstdint>
#include <exception>
#include <functional>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace desac::learner {

class ShardPool {
 public:
  // `thread_init` runs once on each worker before its first job (where torch's
  // intra-op thread count is set, so workers never oversubscribe the cores).
  ShardPool(int workers, std::function<void()> thread_init);
  ~ShardPool();
  ShardPool(const ShardPool&) = delete;
  ShardPool& operator=(const ShardPool&) = delete;

  int workers() const { return static_cast<int>(threads_.size()); }

  // Runs job(w) on worker w for every w and returns when all are done. The
  // first exception a job throws is rethrown here, after all have finished.
  void Run(const std::function<void(int worker)>& job);

  // Shard ownership: item i belongs to worker i mod W.
  static bool Owns(int worker, int workers, int item) { return item % workers == worker; }

 private:
  void Loop(int worker, const std::function<void()>& thread_init);

  absl::Mutex mu_;
  const std::function<void(int)>* job_ ABSL_GUARDED_BY(mu_) = nullptr;
  int64_t generation_ ABSL_GUARDED_BY(mu_) = 0;
  int pending_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::exception_ptr error_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread> threads_;  // set in the constructor only
};

}  // namespace desac::learner
