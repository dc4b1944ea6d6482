#include "common/stats.h"

#include <algorithm>
#include <cmath>

#include "common/random.h"

namespace desac::common {

SampleSummary Summarize(const std::vector<double>& values) {
  SampleSummary s;
  if (values.empty()) return s;
  s.count = static_cast<int64_t>(values.size());
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  s.min = *lo;
  s.max = *hi;
  double sum = 0.0;
  for (double v : values) sum += v;
  s.mean = sum / static_cast<double>(s.count);
  double squares = 0.0;
  for (double v : values) squares += (v - s.mean) * (v - s.mean);
  s.variance = squares / static_cast<double>(s.count);
  return s;
}

std::pair<double, double> WilsonInterval(int64_t successes, int64_t trials, double z) {
  if (trials <= 0) return {0.0, 1.0};
  const double n = static_cast<double>(trials);
  const double p = static_cast<double>(successes) / n;
  const double z2 = z * z;
  const double centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
  const double half = z * std::sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / (1.0 + z2 / n);
  // At none or all the bound is the edge itself; computed, it rounds to ~1e-18 off it.
  return {successes == 0 ? 0.0 : std::max(0.0, centre - half), successes == trials ? 1.0 : std::min(1.0, centre + half)};
}

BootstrapInterval BootstrapMeanDifference(const std::vector<double>& a, const std::vector<double>& b,
                                          int resamples, double confidence, uint64_t seed) {
  Random random(seed);
  auto resampled_mean = [&](const std::vector<double>& v) {
    double sum = 0.0;
    for (size_t i = 0; i < v.size(); ++i) {
      sum += v[(static_cast<uint64_t>(random.NextU32()) * v.size()) >> 32];
    }
    return sum / static_cast<double>(v.size());
  };
  std::vector<double> diffs(resamples);
  for (double& d : diffs) d = resampled_mean(a) - resampled_mean(b);
  std::sort(diffs.begin(), diffs.end());
  const double tail = (1.0 - confidence) / 2.0;
  const auto at = [&](double q) {
    const auto i = static_cast<int64_t>(std::floor(q * (resamples - 1) + 0.5));
    return diffs[std::clamp<int64_t>(i, 0, resamples - 1)];
  };
  return {Summarize(a).mean - Summarize(b).mean, at(tail), at(1.0 - tail)};
}

}  // namespace desac::common
