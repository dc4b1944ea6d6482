#include "env/fast_math.h"

#include <cmath>

#include "gtest/gtest.h"

namespace desac::env::internal {
namespace {

TEST(FastMath, SinCosWithinTwoUlpOfLibmOverTwoTurns) {
  constexpr int kPoints = 1'000'000;
  double worst = 0.0;
  for (int i = 0; i <= kPoints; ++i) {
    const float a = static_cast<float>(-2.0 * M_PI + 4.0 * M_PI * i / kPoints);
    const SinCosResult r = SinCos(a);
    worst = std::fmax(worst, std::fabs(r.sin - std::sin(static_cast<double>(a))));
    worst = std::fmax(worst, std::fabs(r.cos - std::cos(static_cast<double>(a))));
  }
  EXPECT_LT(worst, 2.0 * 0x1p-24);  // 2 ulp of values near 1
}

TEST(FastMath, SinCosExactAtQuadrantPoints) {
  EXPECT_EQ(SinCos(0.0f).sin, 0.0f);
  EXPECT_EQ(SinCos(0.0f).cos, 1.0f);
  EXPECT_NEAR(SinCos(-kPi / 2).sin, -1.0f, 1e-7f);
  EXPECT_NEAR(SinCos(kPi).cos, -1.0f, 1e-7f);
}

TEST(FastMath, ExpWithinTwoUlpOfLibm) {
  constexpr int kPoints = 1'000'000;
  double worst_relative = 0.0;
  for (int i = 0; i <= kPoints; ++i) {
    const float z = static_cast<float>(-87.0 * i / kPoints);
    const double exact = std::exp(static_cast<double>(z));
    worst_relative = std::fmax(worst_relative, std::fabs(ExpNonPositive(z) - exact) / exact);
  }
  EXPECT_LT(worst_relative, 2.0 * 0x1p-23);
}

TEST(FastMath, ExpIsExactlyZeroFarBelowAndOneAtZero) {
  EXPECT_EQ(ExpNonPositive(0.0f), 1.0f);
  EXPECT_EQ(ExpNonPositive(-87.5f), 0.0f);
  EXPECT_EQ(ExpNonPositive(-1e30f), 0.0f);
  EXPECT_EQ(ExpNonPositive(-INFINITY), 0.0f);
}

}  // namespace
}  // namespace desac::env::internal
