// Statistics shared by evaluations: summaries of a sample, binomial intervals,
// and the seed-level comparisons of `desac compare`.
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

// The q-quantile (q in [0, 1]) of ascending `sorted` values, interpolated
// linearly between order statistics (R's type 7, numpy's default). Non-empty.
double SortedQuantile(const std::vector<double>& sorted, double q);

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
                                          int resamples = 10'000, double confidence = 0.95, uint64_t seed = 1);

// The exact two-sided permutation test of the difference in means: the share
// of the ways to split the pooled values into groups of |a| and |b| whose
// |mean difference| is at least the observed one. Every split is counted when
// there are at most `max_exact` of them; otherwise `random_splits` random ones,
// with p = (hits + 1) / (random_splits + 1) (Phipson & Smyth), so p > 0. Both
// samples must be non-empty and hold at most 62 values together.
struct PermutationTest {
  double estimate = 0.0;  // mean(a) - mean(b)
  double p_value = 1.0;
  int64_t splits = 0;  // counted
  bool exact = true;   // every split
};
PermutationTest PermutationTestMeanDifference(const std::vector<double>& a, const std::vector<double>& b,
                                              int64_t max_exact = 10'000, int64_t random_splits = 100'000,
                                              uint64_t seed = 1);

// Welch's t interval for mean(a) - mean(b), with the Welch-Satterthwaite
// degrees of freedom. Needs at least two values on each side; where both
// samples have no spread the interval is the estimate itself.
struct WelchInterval {
  double estimate = 0.0, low = 0.0, high = 0.0, df = 0.0;
};
WelchInterval WelchMeanDifference(const std::vector<double>& a, const std::vector<double>& b, double confidence = 0.95);

// Student's t distribution with `df` > 0 degrees of freedom (df need not be whole).
double StudentTCdf(double t, double df);
double StudentTQuantile(double p, double df);  // p in (0, 1)

// The sample standard deviation (divisor n - 1); 0 for fewer than two values.
double SampleStandardDeviation(const std::vector<double>& values);

// The standard normal distribution's p-quantile, p in (0, 1).
double NormalQuantile(double p);

// The smallest true difference of means that a two-sided test at level
// `alpha` detects with probability `power`, for samples of n_a and n_b values
// with standard deviations sd_a and sd_b: the normal approximation
// (z(1 - alpha/2) + z(power)) * sqrt(sd_a^2/n_a + sd_b^2/n_b).
double MinimumDetectableDifference(double sd_a, int64_t n_a, double sd_b, int64_t n_b, double alpha, double power);

// The interquartile mean (rliable): the mean of the values left after a
// quarter of them, rounded down, is cut from each end (scipy's trim_mean(x, 0.25)).
double InterquartileMean(std::vector<double> values);

// P(X < Y) over every pair of a value x of `x` and y of `y`, ties counting
// one half: rliable's probability of improvement, for a measure where lower
// is better (detection). Both must be non-empty.
double ProbabilityLess(const std::vector<double>& x, const std::vector<double>& y);

// Holm's step-down adjustment of p-values (family-wise error), in the input's order.
std::vector<double> HolmAdjust(const std::vector<double>& p_values);

// How often a 95% interval for mean(a) - mean(b) contains 0 when both samples
// come from one normal distribution, at these sample sizes: the share of
// `trials` simulated cases. The bootstrap's percentile interval falls short
// of 95% at small sizes (about 88% at 5 against 5).
enum class IntervalMethod { kBootstrap, kWelch };
double SimulatedNullCoverage(IntervalMethod method, int n_a, int n_b, int trials = 2'000, int resamples = 2'000,
                             uint64_t seed = 1);

}  // namespace desac::common
