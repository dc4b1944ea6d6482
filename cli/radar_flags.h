// The radar's knobs that the paper leaves open (docs/ENV.md), as flags of every
// command that steps the environment: `desac train`, `desac learner` (its
// periodic evaluations) and `desac actor`.
#pragma once

#include <cstdint>

#include "CLI/CLI.hpp"
#include "env/radar_env.h"

namespace desac::cli {

struct RadarFlags {
  double turn_rate_deg = 6.0;
  int32_t time_limit = 500;
  bool hide_radar_distance = false;
};

inline constexpr const char* kRadarFlagNames[] = {"--turn-rate-deg", "--time-limit", "--hide-radar-distance"};

inline void AddRadarFlags(CLI::App* app, RadarFlags* f) {
  app->add_option("--turn-rate-deg", f->turn_rate_deg, "Largest heading change per step, degrees (the radar's max_turn)")
      ->check(CLI::Range(1e-3, 179.0))
      ->capture_default_str();
  app->add_option("--time-limit", f->time_limit, "Steps before an episode is truncated")
      ->check(CLI::Range(1, 1'000'000))
      ->capture_default_str();
  app->add_flag("--hide-radar-distance", f->hide_radar_distance,
                "Observe 0 instead of the distance to the radar (the position is still observed)");
}

// The flags given on `app`'s command line, over `env`.
inline void ApplyRadarFlags(const RadarFlags& f, const CLI::App& app, env::RadarEnvOptions* env) {
  if (app.count("--turn-rate-deg")) env->max_turn = static_cast<float>(f.turn_rate_deg * 3.14159265358979323846 / 180.0);
  if (app.count("--time-limit")) env->time_limit = f.time_limit;
  if (app.count("--hide-radar-distance")) env->observe_radar_distance = false;
}

}  // namespace desac::cli
