// The radar's options that users set, as an option table.
#pragma once

#include "common/option_table.h"
#include "env/radar_env.h"

namespace desac::env {

// The radar's knobs that the paper leaves open (docs/ENV.md), as an option
// table (common/option_table.h): part of TrainOptions' table and the flags of
// every command that steps the environment.
template <typename F>
void ForEachEnvOption(env::RadarEnvOptions& e, F&& f) {
  using common::OptionInfo;
  f(OptionInfo{"time_limit", "--time-limit", "Steps before an episode is truncated", 1, 1'000'000}, e.time_limit);
  f(OptionInfo{"max_turn", "--turn-rate-deg", "Largest heading change per step, degrees (max_turn, in radians)", 0,
               3.141592653589793, /*min_open=*/true, false, /*flag_scale=*/3.14159265358979323846 / 180.0},
    e.max_turn);
  f(OptionInfo{"observe_radar_distance", "--hide-radar-distance",
               "Observe 0 instead of the distance to the radar (the position is still observed)", -1, 1, false, false,
               1.0, /*flag_negates=*/true},
    e.observe_radar_distance);
}

}  // namespace desac::env
