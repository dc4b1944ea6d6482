// What a training job keeps in a learner checkpoint beside the networks (the
// checkpoint's "extra" entry): its options and counters, typed, with a format
// version. Its keys are model/checkpoint_format.h's.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "env/rollout.h"
#include "job/periodic_eval.h"
#include "job/train_options.h"

namespace desac::job {

// 2: the version is written; 1: checkpoints from before, read the same way.
inline constexpr int kRunStateVersion = 2;

struct RunState {
  TrainOptions options;
  int64_t env_steps = 0;
  int64_t episodes = 0;
  // The last episodes, for the recent return and detection rate of a resumed run.
  std::vector<env::EpisodeRecord> recent_episodes;
  double seconds = 0;  // of training, over every session of the run
  std::optional<PeriodicEval> best_eval;
};

std::string RunStateToJson(const RunState& state);
// InvalidArgument naming `checkpoint` and the key for anything malformed or
// missing, or for a newer format version; never throws.
absl::StatusOr<RunState> RunStateFromJson(const std::string& text, const std::string& checkpoint);

// The run state in a checkpoint file (Learner::ReadExtra, then RunStateFromJson).
absl::StatusOr<RunState> ReadRunState(const std::string& checkpoint);

}  // namespace desac::job
