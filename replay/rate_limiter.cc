#include "replay/rate_limiter.h"

#include <cmath>

#include "fmt/format.h"

namespace desac::replay {

absl::Status RateLimiterOptions::Validate() const {
  if (!std::isfinite(samples_per_insert) || samples_per_insert < 0.0) {
    return absl::InvalidArgumentError(fmt::format("samples_per_insert must be >= 0, got {}", samples_per_insert));
  }
  if (min_size_to_sample < 1) {
    return absl::InvalidArgumentError(fmt::format("min_size_to_sample must be >= 1, got {}", min_size_to_sample));
  }
  if (samples_per_insert > 0.0 && !(error_buffer >= samples_per_insert)) {
    return absl::InvalidArgumentError(
        fmt::format("error_buffer ({}) must be at least samples_per_insert ({}), or inserts could never "
                    "proceed",
                    error_buffer, samples_per_insert));
  }
  return absl::OkStatus();
}

RateLimiter::RateLimiter(const RateLimiterOptions& options) : options_(options) {
  const double offset = options.samples_per_insert * static_cast<double>(options.min_size_to_sample);
  min_diff_ = offset - options.error_buffer;
  max_diff_ = offset + options.error_buffer;
}

double RateLimiter::diff() const {
  return static_cast<double>(inserted_) * options_.samples_per_insert - static_cast<double>(sampled_);
}

bool RateLimiter::CanInsert(int64_t items) const {
  if (options_.samples_per_insert == 0.0) return true;
  if (inserted_ + items <= options_.min_size_to_sample) return true;
  return static_cast<double>(inserted_ + items) * options_.samples_per_insert - static_cast<double>(sampled_) <=
         max_diff_;
}

bool RateLimiter::CanSample(int64_t items) const {
  if (inserted_ < options_.min_size_to_sample) return false;
  if (options_.samples_per_insert == 0.0) return true;
  return diff() - static_cast<double>(items) >= min_diff_;
}

}  // namespace desac::replay
