// The evaluation-episode flags that `desac eval` and `desac compare` share.
#pragma once

#include <cstdint>

#include "CLI/CLI.hpp"
#include "eval/evaluation.h"

namespace desac::cli {

struct EpisodeFlags {
  int64_t episodes = 1000;
  uint64_t seed = 1;
  float detection_scale = 9.0f;
  int threads = 1;
};

// --episodes, --seed, --detection-scale, --threads.
void AddEpisodeFlags(CLI::App* app, EpisodeFlags* flags);
// Copies them into `options` (episodes, seed, the env's detection scale, threads).
void ApplyEpisodeFlags(const EpisodeFlags& flags, eval::EvalOptions* options);

}  // namespace desac::cli
