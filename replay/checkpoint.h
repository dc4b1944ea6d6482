// Checkpoints of a replay buffer (ReplayBuffer::Snapshot), so that a replay
// server restarted after a crash goes on with what it held: restored at start,
// written every `every_seconds` on a thread of its own and once more at Stop,
// each whole or not at all (common::WriteFileDurably). A failed write is
// logged and retried at the next period; the previous checkpoint stays. Each
// is written beside the one it replaces: the folder needs room for two
// snapshots of a full buffer (a failed write says how much it needed).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "replay/replay_buffer.h"

namespace desac::replay {

struct ReplayCheckpointOptions {
  std::string dir;  // empty: no checkpoints
  double every_seconds = 60.0;

  absl::Status Validate() const;
};

// The checkpoint file in `dir`.
std::string ReplayCheckpointPath(const std::string& dir);

// Restores `buffer` from the snapshot file at `path`; false if there is none.
// Unavailable if it exists but cannot be read; InvalidArgument naming `path`
// if it does not restore (the buffer and the file unchanged).
absl::StatusOr<bool> RestoreFromFile(ReplayBuffer* buffer, const std::string& path);

// What the newest checkpoint (written or restored) holds. Thread-safe.
struct ReplayCheckpointState {
  int64_t size = 0, inserted = 0;  // the buffer's, when it was taken
  int64_t written = 0;             // checkpoints written since Start
  double age_seconds = -1;         // since it was taken; -1: none yet
};

class ReplayCheckpointer {
 public:
  // Creates `dir` if missing, removes the temporaries a crash left there,
  // restores `buffer` (which outlives this) from the checkpoint if there is
  // one, then starts the periodic writes. InvalidArgument for bad options, or
  // with the checkpoint's path if it cannot be read or restored (the buffer
  // unchanged); Unavailable if `dir` cannot be made.
  static absl::StatusOr<std::unique_ptr<ReplayCheckpointer>> Start(ReplayBuffer* buffer,
                                                                   const ReplayCheckpointOptions& options);
  ~ReplayCheckpointer();

  // Ends the periodic writes and writes the final checkpoint. Idempotent.
  void Stop();
  // Writes one now; the error says what failed where.
  absl::Status WriteNow();
  // Called after each checkpoint reaches the disk with the inserted count it
  // holds (on the writing thread).
  void SetOnWritten(std::function<void(int64_t inserted)> on_written);
  ReplayCheckpointState state() const;

 private:
  ReplayCheckpointer(ReplayBuffer* buffer, const ReplayCheckpointOptions& options);
  void Loop();
  // What a failed write of a snapshot of `taken` (`snapshot_bytes`) needed,
  // what the folder has, and what waits for it.
  std::string SpaceNeeded(const ReplayInfo& taken, size_t snapshot_bytes) const;

  ReplayBuffer* const buffer_;
  const ReplayCheckpointOptions options_;
  const std::string path_;
  mutable absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  // Until Start succeeds: a failed Start must not overwrite the checkpoint it could not read.
  bool stopped_ ABSL_GUARDED_BY(mu_) = true;
  ReplayCheckpointState state_ ABSL_GUARDED_BY(mu_);
  std::optional<Clock::time_point> taken_at_ ABSL_GUARDED_BY(mu_);  // of the newest checkpoint
  std::function<void(int64_t)> on_written_ ABSL_GUARDED_BY(mu_);
  // One write at a time: the periodic one and Stop's never overlap.
  absl::Mutex write_mu_;
  std::thread thread_;
};

}  // namespace desac::replay
