#include "common/stats.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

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

double SortedQuantile(const std::vector<double>& sorted, double q) {
  const double h = q * (sorted.size() - 1.0);
  const size_t i = static_cast<size_t>(std::floor(h));
  if (i + 1 >= sorted.size()) return sorted.back();
  return sorted[i] + (h - i) * (sorted[i + 1] - sorted[i]);
}

std::pair<double, double> WilsonInterval(int64_t successes, int64_t trials, double z) {
  if (trials <= 0) return {0.0, 1.0};
  const double n = static_cast<double>(trials);
  const double p = static_cast<double>(successes) / n;
  const double z2 = z * z;
  const double centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
  const double half = z * std::sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / (1.0 + z2 / n);
  // At none or all the bound is the edge itself; computed, it rounds to ~1e-18 off it.
  return {successes == 0 ? 0.0 : std::max(0.0, centre - half),
          successes == trials ? 1.0 : std::min(1.0, centre + half)};
}

BootstrapInterval BootstrapMeanDifference(const std::vector<double>& a, const std::vector<double>& b, int resamples,
                                          double confidence, uint64_t seed) {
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

namespace {

double Mean(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0) / v.size(); }

// Sample variance (divisor n - 1).
double SampleVariance(const std::vector<double>& v) {
  const double m = Mean(v);
  double squares = 0.0;
  for (double x : v) squares += (x - m) * (x - m);
  return squares / (v.size() - 1.0);
}

// ln C(n, k), to decide between enumeration and sampling without overflow.
double LogChoose(int n, int k) { return std::lgamma(n + 1.0) - std::lgamma(k + 1.0) - std::lgamma(n - k + 1.0); }

// The continued fraction of the regularised incomplete beta function
// (Numerical Recipes' betacf, modified Lentz).
double BetaContinuedFraction(double a, double b, double x) {
  constexpr double kTiny = 1e-300;
  const double qab = a + b, qap = a + 1.0, qam = a - 1.0;
  double c = 1.0, d = 1.0 - qab * x / qap;
  if (std::fabs(d) < kTiny) d = kTiny;
  d = 1.0 / d;
  double h = d;
  for (int m = 1; m <= 1000; ++m) {
    const int m2 = 2 * m;
    double aa = m * (b - m) * x / ((qam + m2) * (a + m2));
    d = 1.0 + aa * d;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = 1.0 + aa / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    h *= d * c;
    aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
    d = 1.0 + aa * d;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = 1.0 + aa / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1.0) < 1e-15) break;
  }
  return h;
}

// I_x(a, b).
double RegularizedBeta(double a, double b, double x) {
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 1.0;
  const double front =
      std::exp(std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x));
  if (x < (a + 1.0) / (a + b + 2.0)) return front * BetaContinuedFraction(a, b, x) / a;
  return 1.0 - front * BetaContinuedFraction(b, a, 1.0 - x) / b;
}

}  // namespace

PermutationTest PermutationTestMeanDifference(const std::vector<double>& a, const std::vector<double>& b,
                                              int64_t max_exact, int64_t random_splits, uint64_t seed) {
  const int na = static_cast<int>(a.size()), n = static_cast<int>(a.size() + b.size());
  if (a.empty() || b.empty() || n > 62) throw std::invalid_argument("permutation test: need 1..62 values, both sides");
  std::vector<double> pooled = a;
  pooled.insert(pooled.end(), b.begin(), b.end());
  const double total = std::accumulate(pooled.begin(), pooled.end(), 0.0);
  const double nb = n - na;
  // The mean difference of a split is a function of the first group's sum alone.
  const auto difference = [&](double sum_a) { return sum_a / na - (total - sum_a) / nb; };
  PermutationTest t;
  t.estimate = Mean(a) - Mean(b);
  // Splits that equal the observed one in exact arithmetic can differ from it
  // in the last bits; they count as at least as extreme.
  double scale = 0.0;
  for (double v : pooled) scale = std::max(scale, std::fabs(v));
  const double threshold = std::fabs(t.estimate) - 1e-9 * std::max(scale, 1e-300);
  int64_t hits = 0;
  if (LogChoose(n, na) <= std::log(static_cast<double>(max_exact)) + 1e-9) {
    // Gosper's hack walks every n-bit mask with na bits set.
    for (uint64_t mask = (uint64_t{1} << na) - 1; mask < (uint64_t{1} << n);) {
      double sum = 0.0;
      for (int i = 0; i < n; ++i) {
        if (mask >> i & 1) sum += pooled[i];
      }
      hits += std::fabs(difference(sum)) >= threshold;
      ++t.splits;
      const uint64_t c = mask & -mask, r = mask + c;
      mask = (((r ^ mask) >> 2) / c) | r;
    }
    t.p_value = static_cast<double>(hits) / t.splits;
    return t;
  }
  t.exact = false;
  Random random(seed);
  std::vector<double> shuffled = pooled;
  for (int64_t s = 0; s < random_splits; ++s) {
    double sum = 0.0;
    for (int i = 0; i < na; ++i) {  // a partial Fisher-Yates shuffle draws the first group
      const int j = i + static_cast<int>((static_cast<uint64_t>(random.NextU32()) * (n - i)) >> 32);
      std::swap(shuffled[i], shuffled[j]);
      sum += shuffled[i];
    }
    hits += std::fabs(difference(sum)) >= threshold;
  }
  t.splits = random_splits;
  t.p_value = (hits + 1.0) / (random_splits + 1.0);
  return t;
}

double StudentTCdf(double t, double df) {
  const double tail = 0.5 * RegularizedBeta(df / 2.0, 0.5, df / (df + t * t));
  return t >= 0 ? 1.0 - tail : tail;
}

namespace {

// The p-quantile of a distribution symmetric about 0 with this cdf, by bisection.
template <typename Cdf>
double SymmetricQuantile(const Cdf& cdf, double p) {
  if (p == 0.5) return 0.0;
  if (p < 0.5) return -SymmetricQuantile(cdf, 1.0 - p);
  double lo = 0.0, hi = 1.0;
  while (cdf(hi) < p) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-13 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double StudentTQuantile(double p, double df) {
  return SymmetricQuantile([df](double t) { return StudentTCdf(t, df); }, p);
}

double SampleStandardDeviation(const std::vector<double>& values) {
  return values.size() < 2 ? 0.0 : std::sqrt(SampleVariance(values));
}

double NormalQuantile(double p) {
  if (!(p > 0.0 && p < 1.0)) throw std::invalid_argument("normal quantile: p must be in (0, 1)");
  return SymmetricQuantile([](double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }, p);
}

double MinimumDetectableDifference(double sd_a, int64_t n_a, double sd_b, int64_t n_b, double alpha, double power) {
  return (NormalQuantile(1.0 - alpha / 2.0) + NormalQuantile(power)) *
         std::sqrt(sd_a * sd_a / static_cast<double>(n_a) + sd_b * sd_b / static_cast<double>(n_b));
}

WelchInterval WelchMeanDifference(const std::vector<double>& a, const std::vector<double>& b, double confidence) {
  if (a.size() < 2 || b.size() < 2) throw std::invalid_argument("Welch interval: need two values on each side");
  WelchInterval w;
  w.estimate = Mean(a) - Mean(b);
  const double va = SampleVariance(a) / a.size(), vb = SampleVariance(b) / b.size();
  const double se2 = va + vb;
  if (se2 <= 0.0) {
    w.low = w.high = w.estimate;
    w.df = static_cast<double>(a.size() + b.size() - 2);
    return w;
  }
  w.df = se2 * se2 / (va * va / (a.size() - 1.0) + vb * vb / (b.size() - 1.0));
  const double half = StudentTQuantile(0.5 + confidence / 2.0, w.df) * std::sqrt(se2);
  w.low = w.estimate - half;
  w.high = w.estimate + half;
  return w;
}

double InterquartileMean(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t cut = values.size() / 4;
  const std::vector<double> middle(values.begin() + cut, values.end() - cut);
  return Mean(middle);
}

double ProbabilityLess(const std::vector<double>& x, const std::vector<double>& y) {
  double wins = 0.0;
  for (double xi : x) {
    for (double yj : y) wins += xi < yj ? 1.0 : (xi == yj ? 0.5 : 0.0);
  }
  return wins / (static_cast<double>(x.size()) * y.size());
}

std::vector<double> HolmAdjust(const std::vector<double>& p) {
  const size_t m = p.size();
  std::vector<size_t> order(m);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t i, size_t j) { return p[i] < p[j]; });
  std::vector<double> adjusted(m);
  double running = 0.0;
  for (size_t k = 0; k < m; ++k) {
    running = std::max(running, std::min(1.0, (m - k) * p[order[k]]));
    adjusted[order[k]] = running;
  }
  return adjusted;
}

double SimulatedNullCoverage(IntervalMethod method, int n_a, int n_b, int trials, int resamples, uint64_t seed) {
  Random random(seed);
  std::vector<double> a(n_a), b(n_b);
  int covered = 0;
  for (int t = 0; t < trials; ++t) {
    for (double& v : a) v = random.Normal();
    for (double& v : b) v = random.Normal();
    double low, high;
    if (method == IntervalMethod::kBootstrap) {
      const BootstrapInterval i = BootstrapMeanDifference(a, b, resamples, 0.95, DeriveSeed({seed, uint64_t(t)}));
      low = i.low;
      high = i.high;
    } else {
      const WelchInterval i = WelchMeanDifference(a, b);
      low = i.low;
      high = i.high;
    }
    covered += low <= 0.0 && 0.0 <= high;
  }
  return static_cast<double>(covered) / trials;
}

}  // namespace desac::common
