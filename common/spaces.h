// Sizes of the radar task's observation and action, shared by every component.
#pragma once

namespace desac {

// [x / 45, y / 45, sin psi, cos psi, d / 45]; see docs/spec/ENV.md.
inline constexpr int kObservationSize = 5;
// The turn command in [-1, 1].
inline constexpr int kActionSize = 1;

}  // namespace desac
