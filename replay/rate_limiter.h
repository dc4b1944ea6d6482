// A samples-per-insert rate limiter, as in DeepMind's Reverb: it keeps
// `inserted * samples_per_insert - sampled` within `error_buffer` of its value
// at the minimum size, so training does not depend on how fast actors run.
// Sampling waits for `min_size_to_sample` inserted items.
#pragma once

#include <algorithm>
#include <cstdint>

#include "absl/status/status.h"

namespace desac::replay {

struct RateLimiterOptions {
  // Items sampled per item inserted, in steady state (batch size times updates
  // per env step). 0 turns the ratio off: only the minimum size gates.
  double samples_per_insert = 256.0;
  // Items inserted before the first sample.
  int64_t min_size_to_sample = 5000;
  // How far the ratio may drift, in sampled items. Larger lets actors and
  // learner run more independently; it must cover one batch plus one insert.
  double error_buffer = 2560.0;

  absl::Status Validate() const;
};

// Counts and decisions only; not thread-safe (the replay buffer guards it).
class RateLimiter {
 public:
  explicit RateLimiter(const RateLimiterOptions& options);

  bool CanInsert(int64_t items) const;
  bool CanSample(int64_t items) const;
  void Inserted(int64_t items) { inserted_ += items; }
  void Sampled(int64_t items) { sampled_ += items; }
  void Unsampled(int64_t items) { sampled_ -= std::min(items, sampled_); }
  // The counts of a saved limiter.
  void Restore(int64_t inserted, int64_t sampled) {
    inserted_ = inserted;
    sampled_ = sampled;
  }

  int64_t inserted() const { return inserted_; }
  int64_t sampled() const { return sampled_; }
  // inserted * samples_per_insert - sampled, and the band it must stay in.
  double diff() const;
  double min_diff() const { return min_diff_; }
  double max_diff() const { return max_diff_; }
  const RateLimiterOptions& options() const { return options_; }

 private:
  RateLimiterOptions options_;
  double min_diff_, max_diff_;
  int64_t inserted_ = 0, sampled_ = 0;
};

}  // namespace desac::replay
