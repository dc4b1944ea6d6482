// The data behind the paper's figures, from checkpoints: flight paths of the
// deterministic policy (Figure 1) and the critics' uncertainty over the map
// (Figure 2). Plotting itself is `desac plot` (gnuplot).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "env/radar_env.h"

namespace desac::eval {

// (x, y) after every step of the deterministic policy from the start position,
// one path per start heading (degrees), until the episode ends. `env` sets the
// detection scale (a tiny one shows whole paths).
absl::StatusOr<std::vector<std::vector<std::pair<float, float>>>> PolicyPaths(
    const std::string& checkpoint, const std::vector<double>& headings_degrees, const env::RadarEnvOptions& env);

struct UncertaintyGrid {
  std::vector<float> xs, ys;                // grid coordinates, nmi
  std::vector<float> epistemic, aleatoric;  // [ys.size() * xs.size()], row by row in y
};

// u_e and u_a at (s, pi(s)) for s at every grid point with the given heading
// (radians; -pi/2 is due west). FailedPrecondition without quantile critics.
absl::StatusOr<UncertaintyGrid> UncertaintyMap(const std::string& checkpoint, float x_min, float x_max, int nx,
                                               float y_min, float y_max, int ny, float heading,
                                               const env::RadarEnvOptions& env);

}  // namespace desac::eval
