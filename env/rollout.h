// Scripted rollouts of the bare environment (`desac env`) and the episode
// statistics of ENV.md that every evaluation reports.
#pragma once

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stats.h"
#include "env/radar_env.h"
#include "env/registry.h"

namespace desac::env {

// One finished episode.
struct EpisodeRecord {
  double episode_return = 0.0;  // undiscounted sum of rewards
  int32_t length = 0;           // steps
  Outcome outcome = Outcome::kRunning;
  // The smallest distance to the radar over the start and every step, nmi.
  double closest_radar_distance = 0.0;
};

// The closest approach to the radar over a set of episodes: a continuous
// measure of risk that needs fewer episodes than the rare detection. The
// paper's two detection rates correspond to passing at about 6.0 and 6.5 nmi.
inline constexpr double kClosestApproachThresholds[] = {6.0, 6.5, 7.0};
struct ClosestApproach {
  double mean = 0.0, p10 = 0.0, median = 0.0, p90 = 0.0;
  // Share of episodes whose closest approach is below each of kClosestApproachThresholds.
  double below[std::size(kClosestApproachThresholds)] = {};
};

// ENV.md's "outcomes an evaluation reports", over a set of episodes.
struct EpisodeStats {
  int64_t episodes = 0;
  int64_t detected = 0, target = 0, timeout = 0, terminated = 0;  // terminated: Outcome::kTerminated
  common::SampleSummary returns;
  double length_mean = 0.0;
  ClosestApproach closest;

  double detection_rate() const { return Rate(detected); }
  double target_rate() const { return Rate(target); }
  double timeout_rate() const { return Rate(timeout); }
  double terminated_rate() const { return Rate(terminated); }

 private:
  double Rate(int64_t count) const {
    return episodes > 0 ? static_cast<double>(count) / static_cast<double>(episodes) : 0.0;
  }
};

EpisodeStats SummarizeEpisodes(const std::vector<EpisodeRecord>& episodes);

// Starts the closest approach of an episode in `env` just reset, and keeps it
// after each step.
inline void RecordStart(const RadarEnv& env, EpisodeRecord* record) {
  record->closest_radar_distance = env.radar_distance();
}
inline void RecordStep(const RadarEnv& env, const StepResult& step, EpisodeRecord* record) {
  record->episode_return += step.reward;
  record->closest_radar_distance = std::min(record->closest_radar_distance, env.radar_distance());
  if (step.done()) {
    record->length = env.steps();
    record->outcome = step.outcome;
  }
}

enum class ScriptedPolicy { kConstant, kRandom };

struct ScriptedRolloutOptions {
  EnvOptions env;
  ScriptedPolicy policy = ScriptedPolicy::kConstant;
  // Every component of the constant policy's action, in [-1, 1].
  float action = 0.0f;
  int64_t episodes = 1000;
  uint64_t seed = 1;
  // Episodes are split into contiguous blocks, one per thread; the results do
  // not depend on this.
  int threads = 1;

  absl::Status Validate() const;
};

// Episode e runs in the environment seeded EnvSeed(seed, 0, e) (the random
// policy draws from its own stream), so the records are the same for every
// thread count; the closest approach only in the radar. InvalidArgument if
// `options` fail Validate().
absl::StatusOr<std::vector<EpisodeRecord>> RunScriptedEpisodes(const ScriptedRolloutOptions& options);

}  // namespace desac::env
