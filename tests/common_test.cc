#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/durable_file.h"
#include "common/env_spec.h"
#include "common/random.h"
#include "common/stats.h"
#include "gtest/gtest.h"
#include "tests/support/read_file.h"

namespace desac::common {
namespace {

TEST(Mix64, MatchesSplitMix64ReferenceOutputs) {
  // The first outputs of the reference splitmix64 seeded with 0 and with 1.
  EXPECT_EQ(Mix64(0), 0xe220a8397b1dcdafULL);
  EXPECT_EQ(Mix64(1), 0x910a2dec89025cc1ULL);
}

TEST(DeriveSeed, DependsOnEveryCoordinateAndItsOrder) {
  const uint64_t base = DeriveSeed({1, 2, 3});
  EXPECT_EQ(base, DeriveSeed({1, 2, 3}));
  EXPECT_NE(base, DeriveSeed({1, 2, 4}));
  EXPECT_NE(base, DeriveSeed({2, 1, 3}));
  EXPECT_NE(base, DeriveSeed({1, 2, 3, 0}));
}

TEST(Xoshiro128, MatchesReferenceSequence) {
  // Outputs of the reference xoshiro128+ from state {1, 2, 3, 4}.
  uint32_t s0 = 1, s1 = 2, s2 = 3, s3 = 4;
  for (uint32_t expected : {5u, 12295u, 25178119u, 27286542u, 39879690u, 1140358681u}) {
    EXPECT_EQ(Xoshiro128Next(s0, s1, s2, s3), expected);
  }
}

TEST(Random, UniformStaysInItsIntervalAndHasTheRightMean) {
  Random random(42);
  constexpr int kDraws = 200'000;
  double sum = 0.0;
  for (int i = 0; i < kDraws; ++i) {
    const float u = random.Uniform();
    ASSERT_GE(u, 0.0f);
    ASSERT_LT(u, 1.0f);
    sum += u;
  }
  // Mean of U[0,1) is 1/2 with standard error sqrt(1/12 / n); allow 5 sigma.
  EXPECT_NEAR(sum / kDraws, 0.5, 5.0 * std::sqrt(1.0 / 12.0 / kDraws));
  EXPECT_EQ(UniformFromBits(0xffffffffu), 1.0f - 0x1p-24f);
  EXPECT_EQ(UniformFromBits(0u), 0.0f);
}

// Standard normal: mean 0, variance 1 and P(|z| > 1.96) = 0.05, each within
// 5 standard errors of 200,000 draws.
TEST(Random, NormalHasMeanZeroVarianceOneAndNormalTails) {
  Random random(7);
  constexpr int kDraws = 200'000;
  double sum = 0.0, squares = 0.0;
  int beyond = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double z = random.Normal();
    ASSERT_TRUE(std::isfinite(z));
    sum += z;
    squares += z * z;
    beyond += std::fabs(z) > 1.959964;
  }
  EXPECT_NEAR(sum / kDraws, 0.0, 5.0 / std::sqrt(kDraws));
  EXPECT_NEAR(squares / kDraws, 1.0, 5.0 * std::sqrt(2.0 / kDraws));  // Var(z^2) = 2
  EXPECT_NEAR(beyond / double(kDraws), 0.05, 5.0 * std::sqrt(0.05 * 0.95 / kDraws));
}

TEST(Summarize, HandComputedSample) {
  const SampleSummary s = Summarize({1.0, 2.0, 3.0, 4.0});
  EXPECT_EQ(s.count, 4);
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 4.0);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.variance, 1.25);  // population variance
  EXPECT_EQ(Summarize({}).count, 0);
}

TEST(Summarize, KeepsPrecisionForLargeCloseValues) {
  const SampleSummary s = Summarize({1e9 + 1.0, 1e9 + 2.0, 1e9 + 3.0});
  EXPECT_NEAR(s.variance, 2.0 / 3.0, 1e-6);
}

TEST(WilsonInterval, PublishedValues) {
  auto [lo, hi] = WilsonInterval(5, 10);
  EXPECT_NEAR(lo, 0.236593, 1e-6);
  EXPECT_NEAR(hi, 0.763407, 1e-6);
  std::tie(lo, hi) = WilsonInterval(0, 10);
  EXPECT_DOUBLE_EQ(lo, 0.0);
  EXPECT_NEAR(hi, 0.277533, 1e-6);
  std::tie(lo, hi) = WilsonInterval(0, 0);
  EXPECT_EQ(lo, 0.0);
  EXPECT_EQ(hi, 1.0);
}

// None or all: the bound at the edge is exactly 0 or 1 (not 1.7e-18 from
// rounding), the other z^2 / (n + z^2) from it.
TEST(WilsonInterval, NoneAndAllTouchTheEdgeExactly) {
  const double z2 = 1.959963984540054 * 1.959963984540054;
  for (int64_t n : {1, 7, 100, 1000, 2000, 123457}) {
    const auto [lo0, hi0] = WilsonInterval(0, n);
    EXPECT_EQ(lo0, 0.0) << n;
    EXPECT_NEAR(hi0, z2 / (n + z2), 1e-15) << n;
    const auto [lo1, hi1] = WilsonInterval(n, n);
    EXPECT_EQ(hi1, 1.0) << n;
    EXPECT_NEAR(lo1, n / (n + z2), 1e-15) << n;
  }
}

TEST(BootstrapMeanDifference, ConstantArmsHaveNoSpread) {
  const BootstrapInterval i = BootstrapMeanDifference({1, 1, 1}, {0.25, 0.25});
  EXPECT_DOUBLE_EQ(i.estimate, 0.75);
  EXPECT_DOUBLE_EQ(i.low, 0.75);
  EXPECT_DOUBLE_EQ(i.high, 0.75);
}

TEST(BootstrapMeanDifference, PercentilesOfTheResampledMean) {
  // Two seeds {0, 1}: a resample's mean is 0, 1/2 or 1 with probability
  // 1/4, 1/2, 1/4, so the 2.5% and 97.5% points are 0 and 1.
  BootstrapInterval i = BootstrapMeanDifference({0, 1}, {0});
  EXPECT_DOUBLE_EQ(i.estimate, 0.5);
  EXPECT_DOUBLE_EQ(i.low, 0.0);
  EXPECT_DOUBLE_EQ(i.high, 1.0);
  // Twenty seeds, half 0 and half 1: 20 x the resampled mean is Binomial(20,
  // 1/2), whose 2.5% point is 6 (P(X <= 5) = 0.021, P(X <= 6) = 0.058) and
  // 97.5% point 14; b's one seed shifts it by 0.1.
  std::vector<double> a(20, 0.0);
  std::fill(a.begin() + 10, a.end(), 1.0);
  i = BootstrapMeanDifference(a, {0.1});
  EXPECT_DOUBLE_EQ(i.estimate, 0.4);
  EXPECT_NEAR(i.low, 6.0 / 20 - 0.1, 1e-12);
  EXPECT_NEAR(i.high, 14.0 / 20 - 0.1, 1e-12);
  // The same seeds in both arms: the interval straddles 0.
  i = BootstrapMeanDifference(a, a);
  EXPECT_EQ(i.estimate, 0.0);
  EXPECT_LT(i.low, 0.0);
  EXPECT_GT(i.high, 0.0);
}

TEST(PermutationTest, CountsEverySplitOfHandEnumeratedCases) {
  // {1, 2} against {3, 4}: the six splits of {1, 2, 3, 4} into two pairs have
  // differences -2, -1, 0, 0, +1, +2, so |d| >= 2 in two of six.
  PermutationTest t = PermutationTestMeanDifference({1, 2}, {3, 4});
  EXPECT_DOUBLE_EQ(t.estimate, -2.0);
  EXPECT_TRUE(t.exact);
  EXPECT_EQ(t.splits, 6);
  EXPECT_DOUBLE_EQ(t.p_value, 2.0 / 6.0);
  // {0, 0, 0} against {1, 1, 1}: of the 20 splits only the observed one and
  // its mirror reach |d| = 1.
  t = PermutationTestMeanDifference({0, 0, 0}, {1, 1, 1});
  EXPECT_EQ(t.splits, 20);
  EXPECT_DOUBLE_EQ(t.p_value, 0.1);
  // {1, 2, 3} against {4, 5}: the 10 splits' first groups sum to 6..12
  // (sums 6, 7, 8, 8, 9, 9, 10, 10, 11, 12 with a total of 15), d = s/3 -
  // (15 - s)/2; observed s = 6 gives d = -2.5, and only s = 6 and s = 12
  // (d = +2.5) reach |d| >= 2.5: p = 2/10.
  t = PermutationTestMeanDifference({1, 2, 3}, {4, 5});
  EXPECT_DOUBLE_EQ(t.estimate, -2.5);
  EXPECT_EQ(t.splits, 10);
  EXPECT_DOUBLE_EQ(t.p_value, 0.2);
  // Identical samples: every split is at least as extreme as d = 0.
  EXPECT_DOUBLE_EQ(PermutationTestMeanDifference({0.1, 0.2}, {0.2, 0.1}).p_value, 1.0);
  // One value a side: two splits, both |d| = |a - b|.
  EXPECT_DOUBLE_EQ(PermutationTestMeanDifference({0.3}, {0.1}).p_value, 1.0);
}

TEST(PermutationTest, RandomSplitsAgreeWithTheExactCountWithinMonteCarloError) {
  // Ten against ten has 184,756 splits: over the default 10,000 it samples,
  // and its p must agree with the full count within 4 standard errors.
  std::vector<double> a, b;
  Random random(5);
  for (int i = 0; i < 10; ++i) {
    a.push_back(random.Normal());
    b.push_back(random.Normal() + 0.8);
  }
  const PermutationTest sampled = PermutationTestMeanDifference(a, b);
  const PermutationTest exact = PermutationTestMeanDifference(a, b, /*max_exact=*/200'000);
  EXPECT_FALSE(sampled.exact);
  EXPECT_EQ(sampled.splits, 100'000);
  EXPECT_TRUE(exact.exact);
  EXPECT_EQ(exact.splits, 184'756);
  const double se = std::sqrt(exact.p_value * (1 - exact.p_value) / sampled.splits);
  EXPECT_NEAR(sampled.p_value, exact.p_value, 4 * se + 1e-5) << exact.p_value;
  EXPECT_GT(exact.p_value, 0.0);
  EXPECT_LT(exact.p_value, 1.0);
}

TEST(StudentT, QuantilesMatchTheTables) {
  // Two-sided 95% critical values of Student's t (any statistics table).
  const std::pair<double, double> table[] = {{1, 12.706205}, {2, 4.302653},  {4, 2.776445}, {5, 2.570582},
                                             {8, 2.306004},  {10, 2.228139}, {30, 2.042272}};
  for (const auto& [df, t] : table) EXPECT_NEAR(StudentTQuantile(0.975, df), t, 1e-5) << df;
  EXPECT_NEAR(StudentTQuantile(0.995, 10), 3.169273, 1e-5);
  EXPECT_NEAR(StudentTQuantile(0.025, 4), -2.776445, 1e-5);
  EXPECT_NEAR(StudentTCdf(0.0, 3.5), 0.5, 1e-15);
  // df = 1 is the Cauchy distribution: F(t) = 1/2 + atan(t) / pi.
  EXPECT_NEAR(StudentTCdf(2.0, 1), 0.5 + std::atan(2.0) / M_PI, 1e-12);
}

TEST(Normal, QuantilesAndTheMinimumDetectableDifference) {
  // Any normal table.
  EXPECT_NEAR(NormalQuantile(0.975), 1.959964, 1e-6);
  EXPECT_NEAR(NormalQuantile(0.8), 0.841621, 1e-6);
  EXPECT_NEAR(NormalQuantile(0.9875), 2.241403, 1e-6);
  EXPECT_NEAR(NormalQuantile(0.05), -1.644854, 1e-6);
  EXPECT_EQ(NormalQuantile(0.5), 0.0);
  EXPECT_THROW(NormalQuantile(1.0), std::invalid_argument);
  EXPECT_NEAR(SampleStandardDeviation({1, 2, 3, 4}), std::sqrt(5.0 / 3.0), 1e-15);  // squares 5, divisor 3
  EXPECT_EQ(SampleStandardDeviation({7}), 0.0);
  // 10 against 10 seeds, sd 0.036 and 0.034, 80% power at alpha 0.025:
  // (2.241403 + 0.841621) * sqrt((0.036^2 + 0.034^2) / 10) = 3.083024 * 0.015659 = 0.048277.
  EXPECT_NEAR(MinimumDetectableDifference(0.036, 10, 0.034, 10, 0.025, 0.8), 0.048277, 2e-6);
  // One side without spread: sd 0.1 over 4 values at alpha 0.05, 50% power: 1.959964 * 0.05.
  EXPECT_NEAR(MinimumDetectableDifference(0.1, 4, 0.0, 9, 0.05, 0.5), 0.0979982, 1e-6);
}

TEST(WelchMeanDifference, HandComputedInterval) {
  // {1, 2, 3} against {4, 5, 6}: variances 1 and 1, se^2 = 1/3 + 1/3, and
  // Welch-Satterthwaite df = (2/3)^2 / (2 (1/3)^2 / 2) = 4: -3 +- 2.776445 sqrt(2/3).
  const WelchInterval w = WelchMeanDifference({1, 2, 3}, {4, 5, 6});
  EXPECT_DOUBLE_EQ(w.estimate, -3.0);
  EXPECT_NEAR(w.df, 4.0, 1e-12);
  EXPECT_NEAR(w.low, -3.0 - 2.776445 * std::sqrt(2.0 / 3.0), 1e-5);
  EXPECT_NEAR(w.high, -3.0 + 2.776445 * std::sqrt(2.0 / 3.0), 1e-5);
  // Unequal variances: {0, 2} (var 2) against {0, 0, 3} (var 3): se^2 = 1 + 1,
  // df = 4 / (1/1 + 1/2) = 8/3.
  EXPECT_NEAR(WelchMeanDifference({0, 2}, {0, 0, 3}).df, 8.0 / 3.0, 1e-12);
  const WelchInterval flat = WelchMeanDifference({1, 1}, {0.5, 0.5});
  EXPECT_DOUBLE_EQ(flat.low, 0.5);
  EXPECT_DOUBLE_EQ(flat.high, 0.5);
}

TEST(SeedStatistics, InterquartileMeanProbabilityOfImprovementAndHolm) {
  // Ten values: two cut from each end, the mean of 3..8.
  EXPECT_DOUBLE_EQ(InterquartileMean({10, 1, 9, 2, 8, 3, 7, 4, 6, 5}), 5.5);
  EXPECT_DOUBLE_EQ(InterquartileMean({100, 0, 1, 2, 3}), 2.0);  // one cut from each end
  EXPECT_DOUBLE_EQ(InterquartileMean({4, 2, 3}), 3.0);          // none cut
  // x = {0, 1}, y = {1, 2}: pairs (0,1) (0,2) (1,2) win, (1,1) ties: 3.5 / 4.
  EXPECT_DOUBLE_EQ(ProbabilityLess({0, 1}, {1, 2}), 0.875);
  EXPECT_DOUBLE_EQ(ProbabilityLess({1, 2}, {0, 1}), 0.125);
  // Holm: sorted 0.01, 0.03, 0.04 times 3, 2, 1 -> 0.03, 0.06, 0.06 (monotone).
  const std::vector<double> holm = HolmAdjust({0.04, 0.01, 0.03});
  EXPECT_NEAR(holm[0], 0.06, 1e-15);
  EXPECT_NEAR(holm[1], 0.03, 1e-15);
  EXPECT_NEAR(holm[2], 0.06, 1e-15);
  EXPECT_EQ(HolmAdjust({0.6, 0.7}), (std::vector<double>{1.0, 1.0}));
}

TEST(SimulatedNullCoverage, MatchesTheoryWithinMonteCarloError) {
  constexpr int kTrials = 2000;
  const double se = std::sqrt(0.95 * 0.05 / kTrials);
  // Welch's interval is (nearly) exact for normal data at any size.
  EXPECT_NEAR(SimulatedNullCoverage(IntervalMethod::kWelch, 5, 5, kTrials), 0.95, 4 * se + 0.005);
  // The percentile bootstrap of a difference of means is about the normal
  // interval with the plug-in variance (divisor n): at 5 against 5 it covers
  // P(|t_8| < 1.96 sqrt(4/5)) = 0.882, short of 0.95; the small-sample
  // discreteness of the bootstrap adds up to ~0.02.
  const double expected = 2 * StudentTCdf(1.959964 * std::sqrt(0.8), 8) - 1;
  EXPECT_NEAR(expected, 0.882, 0.002);
  EXPECT_NEAR(SimulatedNullCoverage(IntervalMethod::kBootstrap, 5, 5, kTrials, 1000), expected, 4 * se + 0.02);
  // One value a side: the bootstrap interval is the difference itself, never 0.
  EXPECT_EQ(SimulatedNullCoverage(IntervalMethod::kBootstrap, 1, 1, 200, 100), 0.0);
}

TEST(SortedQuantile, InterpolatesBetweenOrderStatistics) {
  const std::vector<double> v = {1, 2, 3, 4, 5};
  EXPECT_DOUBLE_EQ(SortedQuantile(v, 0.5), 3.0);
  EXPECT_DOUBLE_EQ(SortedQuantile(v, 0.1), 1.4);  // h = 0.4
  EXPECT_DOUBLE_EQ(SortedQuantile(v, 0.9), 4.6);
  EXPECT_DOUBLE_EQ(SortedQuantile(v, 1.0), 5.0);
  EXPECT_DOUBLE_EQ(SortedQuantile({7}, 0.3), 7.0);
}

TEST(DurableFile, WritesCopiesAndCleansUpAndSaysWhatFailed) {
  const std::string dir = ::testing::TempDir() + "durable_file_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string a = dir + "/a.bin", b = dir + "/b.bin";
  const std::string bytes("one\0two", 7);
  ASSERT_TRUE(WriteFileDurably(a, bytes).ok());
  EXPECT_EQ(testing::ReadFile(a), bytes);
  ASSERT_TRUE(WriteFileDurably(a, "shorter").ok());  // replaces, truncated
  EXPECT_EQ(testing::ReadFile(a), "shorter");
  ASSERT_TRUE(CopyFileDurably(a, b).ok());
  EXPECT_EQ(testing::ReadFile(b), "shorter");
  EXPECT_FALSE(std::filesystem::exists(TemporaryOf(a)));
  EXPECT_EQ(CopyFileDurably(dir + "/none", b).code(), absl::StatusCode::kNotFound);
  const absl::Status no_dir = WriteFileDurably(dir + "/missing/c.bin", "x");
  EXPECT_EQ(no_dir.code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(no_dir.message().find("missing/c.bin.tmp': No such file or directory"), std::string::npos) << no_dir;
  std::ofstream(TemporaryOf(a)) << "half";
  std::ofstream(dir + "/x.tmp") << "half";
  EXPECT_EQ(RemoveStaleTemporaries(dir), 2);
  EXPECT_EQ(testing::ReadFile(a), "shorter");
  EXPECT_EQ(RemoveStaleTemporaries(dir + "/missing"), 0);
}

TEST(EnvSpec, ValidatesSizesAndComparesShapes) {
  EXPECT_TRUE((EnvSpec{"radar", 5, 1}).Validate().ok());
  EXPECT_FALSE((EnvSpec{"radar", 0, 1}).Validate().ok());
  EXPECT_FALSE((EnvSpec{"radar", 5, kMaxSpaceSize + 1}).Validate().ok());
  EXPECT_TRUE((EnvSpec{"a", 5, 1}).CheckSameShape({"b", 5, 1}).ok());
  const absl::Status s = EnvSpec{"a", 5, 1}.CheckSameShape({"b", 4, 2});
  EXPECT_EQ(s.message(), "environment shapes differ: 'a' has observations of 5 and actions of 1, 'b' 4 and 2");
  EXPECT_EQ(EnvParametersText({{"detection_scale", 9.0f}, {"b", 0.5f}}), "b=0.5, detection_scale=9");
  EXPECT_EQ(EnvParametersText({}), "none");
}

// tests/support/test_main.cc: TempDir() is this process's own, fresh directory.
TEST(TestMain, EachTestProcessHasItsOwnTemporaryDirectory) {
  const std::filesystem::path dir = ::testing::TempDir();
  EXPECT_EQ(dir.parent_path().parent_path(), std::filesystem::temp_directory_path()) << dir;  // TMP/desac-test-X/
  EXPECT_EQ(dir.parent_path().filename().string().rfind("desac-test-", 0), 0u) << dir;
  EXPECT_TRUE(std::filesystem::is_directory(dir));
}

}  // namespace
}  // namespace desac::common
