// Statistics shared by evaluations: summaries of a sample and binomial intervals.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

namespace desac::common {

// Min, mean, max and population variance (divisor n) of a sample.
struct SampleSummary {
  int64_t count = 0;
  double min = 0.0;
  double mean = 0.0;
  double max = 0.0;
  double variance = 0.0;
};

// All zero for an empty sample. Two-pass, so the variance keeps its precision
// when the values are large and close together.
SampleSummary Summarize(const std::vector<double>& values);

// The Wilson score interval for `successes` out of `trials` at normal quantile
// `z` (1.96 for 95%). Returns (0, 1) when trials is 0.
std::pair<double, double> WilsonInterval(int64_t successes, int64_t trials, double z = 1.959963984540054);

// A seed-level comparison of two methods from their per-seed values: the
// difference of means, mean(a) - mean(b), with a percentile bootstrap interval
// that resamples the seeds of each method with replacement (stratified by
// method, as rliable does). Both samples must be non-empty.
struct BootstrapInterval {
  double estimate = 0.0, low = 0.0, high = 0.0;
};
BootstrapInterval BootstrapMeanDifference(const std::vector<double>& a, const std::vector<double>& b,
                                          int resamples = 10'000, double confidence = 0.95,
                                          uint64_t seed = 1);

}  // namespace desac::common
