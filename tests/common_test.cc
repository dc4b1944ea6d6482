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
