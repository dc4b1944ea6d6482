// The files of a run directory: checkpoint.pt, best.pt, metrics.jsonl, the
// embedded replay's replay.snapshot and the final eval.json / eval.md. Paths
// and their rules in one place.
#pragma once

#include <cstdint>
#include <fstream>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "eval/evaluation.h"
#include "job/periodic_eval.h"
#include "job/run_state.h"
#include "job/train_options.h"
#include "nlohmann/json_fwd.hpp"
#include "replay/replay_buffer.h"

namespace desac::job {

// The environment a checkpoint was trained in, for evaluating it there: its
// train options' environment (the radar of ENV.md's defaults for a bare
// learner checkpoint, which has none). NotFound / InvalidArgument for a file that is not a checkpoint.
absl::StatusOr<env::EnvOptions> TrainedEnvOptions(const std::string& checkpoint);
// The radar a checkpoint was trained in; InvalidArgument for another environment.
absl::StatusOr<env::RadarEnvOptions> TrainedRadar(const std::string& checkpoint);

class RunFiles {
 public:
  RunFiles() = default;
  explicit RunFiles(std::string dir) : dir_(std::move(dir)) {}

  std::string Checkpoint() const { return dir_ + "/checkpoint.pt"; }
  std::string Best() const { return dir_ + "/best.pt"; }
  std::string Metrics() const { return dir_ + "/metrics.jsonl"; }
  // The options the run trains with, as a --config file.
  std::string Config() const { return dir_ + "/config.json"; }
  // The newest weights version published, kept outside the checkpoint.
  std::string PublishedVersionFile() const { return dir_ + "/published_version"; }
  // The in-process replay buffer as it was at the last checkpoint.
  std::string ReplaySnapshot() const;

  // Creates the directory; FailedPrecondition if it holds a checkpoint
  // already (a run is never overwritten).
  absl::Status CreateForNewRun() const;
  // ReadRunState of Checkpoint().
  absl::StatusOr<RunState> ReadRunState() const { return job::ReadRunState(Checkpoint()); }
  // Keeps the metrics rows of updates <= `updates`: after a crash, the rows
  // written since the last checkpoint come again when the run resumes.
  absl::Status TruncateMetrics(int64_t updates) const;
  // metrics.jsonl for appending.
  absl::StatusOr<std::ofstream> OpenMetrics() const;
  // Written at every publication (atomically, not flushed to the device:
  // it has to survive the process, as often as once a second).
  absl::Status RecordPublishedVersion(int64_t version) const;
  // The recorded version; nullopt if none was (or the file is not a number).
  std::optional<int64_t> PublishedVersion() const;
  // What a crash left half-written here (*.tmp), removed; how many.
  int RemoveStaleTemporaries() const;
  // config.json := `options` (with `desac train --config`, it trains the same
  // run) and "provenance": the earlier file's list (a resumed run's) with this
  // session's entry appended: the binary's commit, dirty flag and compiler, the
  // kernels' ISA, the CPU, torch's threads and the update it started from.
  // `desac train --config` ignores "provenance".
  absl::Status WriteConfig(const TrainOptions& options, int64_t from_update) const;
  // The checkpoint kept for update `update` (TrainOptions::keep_checkpoints).
  std::string KeptCheckpoint(int64_t update) const;
  // KeptCheckpoint(update) := checkpoint.pt, durably.
  absl::Status KeepCheckpoint(int64_t update) const;
  // replay.snapshot := `buffer`'s Snapshot, durably.
  absl::Status SaveReplay(const replay::ReplayBuffer& buffer) const;
  // Restores `buffer` from replay.snapshot: false if there is none (a run of
  // an older version); InvalidArgument naming the file, the buffer unchanged,
  // if it cannot be restored.
  absl::StatusOr<bool> RestoreReplay(replay::ReplayBuffer* buffer) const;
  // best.pt := checkpoint.pt, durably.
  absl::Status CopyCheckpointToBest() const;
  // eval.json and eval.md: the last checkpoint (at `update`) and, when there
  // is one, best.pt with the periodic evaluation that chose it (and its own
  // final result where `best_result` is given).
  absl::Status WriteFinalEvaluation(const eval::EvalOptions& options, int64_t update, const eval::EvalResult& last,
                                    const PeriodicEval* best, const eval::EvalResult* best_result) const;

 private:
  std::string dir_;
};

}  // namespace desac::job
