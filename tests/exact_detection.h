// ENV.md's exact detection probability of a scripted flight, computed in double
// precision independently of the environment's code, for tests to compare with.
#pragma once

#include <cmath>

namespace desac::testing {

struct ExactFlight {
  double detection_probability;  // 1 - prod_k (1 - p_d(x_k, y_k))
  int length;                    // steps, if not detected
  double clean_return;           // return, if not detected
};

// A flight from (45, 0) at `heading` (radians) with a constant action, under
// ENV.md's default constants and detection scale `sigma2`.
inline ExactFlight ExactConstantFlight(double heading, double action, double sigma2) {
  constexpr double kPi = 3.14159265358979323846;
  const double v = 1.0 / 3.0;
  const double turn = std::fmax(-1.0, std::fmin(1.0, action)) * 6.0 * kPi / 180.0;
  double x = 45.0, y = 0.0, psi = heading, undetected = 1.0, clean_return = 0.0;
  for (int t = 1; t <= 500; ++t) {
    psi += turn;
    x += v * std::sin(psi);
    y += v * std::cos(psi);
    clean_return += 0.05 * std::exp(-x * x / 100.0);
    if (x <= 0.0) return {1.0 - undetected, t, clean_return + 100.0};  // never checked here
    undetected *= 1.0 - std::exp(-((x - 20.0) * (x - 20.0) + y * y) / sigma2);
  }
  return {1.0 - undetected, 500, clean_return};
}

// The same, averaged over a start heading uniform in [-pi, pi) (midpoint rule).
inline double ExactRandomHeadingDetection(double action, double sigma2, int points = 7200) {
  constexpr double kPi = 3.14159265358979323846;
  double sum = 0.0;
  for (int i = 0; i < points; ++i) {
    sum += ExactConstantFlight(-kPi + 2.0 * kPi * (i + 0.5) / points, action, sigma2).detection_probability;
  }
  return sum / points;
}

// Half-width of a 4-sigma binomial band for a rate p measured over n trials.
inline double FourSigma(double p, int n) { return 4.0 * std::sqrt(p * (1.0 - p) / n); }

}  // namespace desac::testing
