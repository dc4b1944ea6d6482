// Branch-free float sin/cos and exp for the environment's step kernel.
//
// libm's sinf/cosf/expf are calls that block vectorisation; these are inline
// polynomial versions (Cephes coefficients, within 2 ulp of libm on the ranges
// the environment uses) that GCC vectorises across environments. Internal to
// desac_env.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

namespace desac::env::internal {

inline constexpr float kPi = 3.14159265358979f;
inline constexpr float kTwoPi = 6.28318530717959f;

// Nearest integer, halves away from zero, for |v| < 2^31. A plain conversion,
// so it vectorises without SSE4.1's round instructions.
inline int32_t RoundToInt(float v) { return static_cast<int32_t>(v + std::copysign(0.5f, v)); }

struct SinCosResult {
  float sin;
  float cos;
};

// sin and cos of an angle in [-2*pi, 2*pi].
inline SinCosResult SinCos(float angle) {
  const int32_t q = RoundToInt(angle * 0.636619772367581f);  // quadrant: angle / (pi/2)
  const float qf = static_cast<float>(q);
  // Cody-Waite reduction: pi/2 in three parts whose products with a small q are exact.
  float r = angle - qf * 1.5703125f;
  r -= qf * 4.837512969970703125e-4f;
  r -= qf * 7.54978995489188216e-8f;
  const float r2 = r * r;
  const float s = r + r * r2 * (-1.6666654611e-1f + r2 * (8.3321608736e-3f + r2 * -1.9515295891e-4f));
  const float c =
      1.0f - 0.5f * r2 + r2 * r2 * (4.166664568298827e-2f + r2 * (-1.388731625493765e-3f + r2 * 2.443315711809948e-5f));
  const int32_t quadrant = q & 3;
  const float sin_abs = (quadrant & 1) ? c : s;
  const float cos_abs = (quadrant & 1) ? s : c;
  return {(quadrant & 2) ? -sin_abs : sin_abs, ((quadrant + 1) & 2) ? -cos_abs : cos_abs};
}

// e^z for z <= 0 (up to about +88 also works); exactly 0 below -87, where
// libm's result is under 1.7e-38.
inline float ExpNonPositive(float z) {
  const float zc = std::max(z, -87.0f);
  const int32_t n = RoundToInt(zc * 1.44269504088896341f);  // z / ln 2
  const float nf = static_cast<float>(n);
  float r = zc - nf * 0.693359375f;
  r -= nf * -2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * (r * r) + r + 1.0f;
  const int32_t bits = (n + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
  // A multiply, not a select: GCC turns selects that share a condition into branches.
  return p * scale * static_cast<float>(z >= -87.0f);
}

}  // namespace desac::env::internal
