// Scripted rollouts of the bare environment (`desac env`) and the episode
// statistics of ENV.md that every evaluation reports.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stats.h"
#include "env/radar_env.h"

namespace desac::env {

// One finished episode.
struct EpisodeRecord {
  double episode_return = 0.0;  // undiscounted sum of rewards
  int32_t length = 0;           // steps
  Outcome outcome = Outcome::kRunning;
};

// ENV.md's "outcomes an evaluation reports", over a set of episodes.
struct EpisodeStats {
  int64_t episodes = 0;
  int64_t detected = 0, target = 0, timeout = 0;
  common::SampleSummary returns;
  double length_mean = 0.0;

  double detection_rate() const { return Rate(detected); }
  double target_rate() const { return Rate(target); }
  double timeout_rate() const { return Rate(timeout); }

 private:
  double Rate(int64_t count) const {
    return episodes > 0 ? static_cast<double>(count) / static_cast<double>(episodes) : 0.0;
  }
};

EpisodeStats SummarizeEpisodes(const std::vector<EpisodeRecord>& episodes);

enum class ScriptedPolicy { kConstant, kRandom };

struct ScriptedRolloutOptions {
  RadarEnvOptions env;
  ScriptedPolicy policy = ScriptedPolicy::kConstant;
  // The action of the constant policy, in [-1, 1].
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
// thread count. InvalidArgument if `options` fail Validate().
absl::StatusOr<std::vector<EpisodeRecord>> RunScriptedEpisodes(
    const ScriptedRolloutOptions& options);

}  // namespace desac::env
