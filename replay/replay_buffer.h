// The replay buffer: a fixed-capacity ring of transitions with uniform
// sampling, gated by a samples-per-insert rate limiter. Used in-process by
// `desac train` and wrapped by the replay server.
//
// Thread-safe: every public method may be called from any thread. Inserts
// and samples the rate limiter holds back wait in one queue, in arrival order,
// with a completion callback (Enqueue) or blocking up to a deadline (Insert,
// Sample); Close() ends them all.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/random.h"
#include "replay/batch_source.h"
#include "replay/rate_limiter.h"
#include "replay/transitions.h"

namespace desac::replay {

struct ReplayBufferOptions {
  // The environment whose transitions it stores: chunks of other sizes are refused.
  EnvSpec spec;
  // Transitions kept; the oldest is overwritten first.
  int64_t capacity = 150'000;
  RateLimiterOptions limiter;
  // Seed of the sampling stream.
  uint64_t seed = 1;
  // What an inserted transition may hold (the environment's range).
  TransitionBounds bounds;
  // Sample also waits until the rate limiter blocks inserts (the actors have
  // filled its window), so that with one in-process actor each batch is drawn
  // from the same buffer contents whatever the threads' timing: `desac train`
  // runs are reproducible. Costs nothing while the actors are faster than the
  // learner; no effect without a limiter (samples_per_insert 0).
  bool sample_when_saturated = false;

  absl::Status Validate() const;
};

// A chunk's place in the stream of the actor process that wrote it. A chunk
// resent after a reconnect carries the same id, and the rows of it the buffer
// already holds are not inserted again.
struct ChunkId {
  uint64_t writer = 0;   // random per writer process; 0: no id (every call inserts)
  int64_t sequence = 0;  // 1, 2, ... in the writer's order (with no writer: the caller's own numbering)
};

// Where an insert stands.
struct InsertProgress {
  int64_t rows = 0;      // of its chunk, held by the buffer (whoever inserted them)
  int64_t inserted = 0;  // the buffer's inserted count when the last of them went in
  int64_t sampled = 0;   // and its sampled count then
};

// A call waiting in the buffer's queue until the rate limiter lets it on.
// The queue is the buffer's only one: the blocking Insert and Sample and the
// replay service's calls all wait in it, in arrival order. The caller owns a
// request; once queued, it (and what it points to) stays alive and unchanged
// until its on_done has run or Withdraw took it back. on_done runs once,
// outside the buffer's lock, on the thread whose call let the request go on
// (inside Enqueue, if it can go at once); it must not block, and may queue
// the next request.
struct InsertRequest {
  const Transitions* chunk = nullptr;
  ChunkId id;
  // OK: all of the chunk is held; InvalidArgument: refused, nothing of it
  // inserted; Cancelled: the buffer closed, `progress.rows` of it in.
  std::function<void(const absl::Status&, const InsertProgress&)> on_done;
  // The buffer's while queued; read it in on_done or after Withdraw.
  InsertProgress progress;
};

struct SampleRequest {
  int64_t n = 0;
  Transitions* out = nullptr;  // replaced by n rows drawn uniformly with replacement
  // OK: *out holds the batch; Cancelled: the buffer closed, *out unchanged.
  std::function<void(const absl::Status&)> on_done;
};

class ReplayBuffer final : public BatchSource {
 public:
  // InvalidArgument if `options` fail Validate().
  static absl::StatusOr<std::unique_ptr<ReplayBuffer>> Create(const ReplayBufferOptions& options);

  // Queues the request behind the waiting ones; the queue then moves on. An
  // insert goes in row by row as the limiter allows, whole before the next
  // insert starts; with an id, the rows of it the buffer already holds are
  // not inserted again (a chunk older than its writer's newest is held
  // whole). Its chunk is checked first: sizes that are not the spec's or
  // values ValidateTransitions refuses end it with InvalidArgument.
  void Enqueue(InsertRequest* request);
  void Enqueue(SampleRequest* request);
  // Takes a request back out of the queue: true if it was waiting (its
  // on_done will not run; an insert's progress says what of it went in),
  // false if it is done or its on_done is on its way.
  bool Withdraw(InsertRequest* request);
  bool Withdraw(SampleRequest* request);

  // The blocking forms, a request waited for up to the deadline:
  // DeadlineExceeded or Cancelled (Close) leave *progress's rows in, or *out unchanged.
  absl::Status Insert(const Transitions& chunk, Clock::time_point deadline, InsertProgress* progress = nullptr,
                      const ChunkId& id = {});
  absl::Status Sample(int64_t n, Transitions* out, Clock::time_point deadline) override;
  // Without waiting: TryInsert inserts what the limiter lets in now of the
  // chunk from *done on, advancing *done (with an id, *done is then the rows
  // the buffer holds, as above): OK once all of it is in, Unavailable while
  // the limiter holds the rest; InvalidArgument (nothing inserted) as
  // Enqueue, checked when *done is 0. TrySample: OK, or Unavailable where a
  // request would wait. Both: Cancelled once closed; what they change moves
  // the queue on.
  absl::Status TryInsert(const Transitions& chunk, int64_t* done, const ChunkId& id = {});
  absl::Status TrySample(int64_t n, Transitions* out);
  // Takes back n sampled transitions that never reached their caller (a
  // stream whose write failed): the rate limiter counts them as not sampled,
  // and a waiting sample may go.
  void ReturnSamples(int64_t n);
  // Waits until n inserts wait in the queue (their writers are all held back
  // by the limiter) or the buffer closed, up to the deadline; false at it.
  bool AwaitWaitingInserts(int64_t n, Clock::time_point deadline) const;
  // Ends every waiting request with Cancelled, as it does later ones. Idempotent.
  void Close() override;

  ReplayInfo Info() const override;

  // The whole state (contents, limiter counts, sampling stream, refused
  // chunks, writers' positions) as bytes, taken at one instant: what a
  // checkpoint holds. *info: the buffer's Info at that instant.
  std::string Snapshot(ReplayInfo* info = nullptr) const;
  // Replaces the state with a Snapshot's. InvalidArgument, the state
  // unchanged, if the bytes are not a snapshot or are corrupt (a checksum
  // covers them), hold values the bounds refuse, or come from a buffer of
  // another environment or capacity.
  absl::Status Restore(std::string_view bytes);

 private:
  // Where a writer's stream stands: chunk `sequence` has `rows` rows in.
  struct WriterPosition {
    int64_t sequence = 0, rows = 0;
    int64_t touched = 0;  // inserted count at its last row, to forget the oldest writer first
  };

  // A request whose on_done is due, to run after the lock is released.
  struct Completion {
    InsertRequest* insert = nullptr;
    SampleRequest* sample = nullptr;
    absl::Status status;
  };
  using Completions = std::vector<Completion>;
  // One waiting request: exactly one of the two is set.
  struct Waiting {
    InsertRequest* insert = nullptr;
    SampleRequest* sample = nullptr;
  };

  explicit ReplayBuffer(const ReplayBufferOptions& options);
  absl::Status CheckShape(const Transitions& chunk) const;
  absl::Status CheckChunk(const Transitions& chunk, const ChunkId& id) const;
  // Queues `w` (or ends it at once if the buffer is closed) and moves the
  // queue on, then runs what completed.
  void EnqueueChecked(Waiting w, const absl::Status& valid);
  // What the limiter lets in now of the chunk from *done on (see TryInsert).
  absl::Status InsertNow(const Transitions& chunk, const ChunkId& id, int64_t* done) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status SampleNow(int64_t n, Transitions* out) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Passes over the queue in arrival order until one lets nothing go on (an
  // insert may let a sample go, and the other way round).
  void Advance(Completions* done) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  static void Run(Completions& done);
  template <typename Request>
  bool WithdrawWaiting(Request* request, Request* Waiting::*field);
  void InsertRow(const Transitions& chunk, int64_t i) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  ReplayInfo InfoLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The writer's position, new if unknown.
  WriterPosition& Writer(uint64_t writer) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The snapshot's bytes, not yet sealed (replay/snapshot_format.h).
  std::string EncodeSnapshotLocked(ReplayInfo* info) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool MaySample(int64_t n) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // n rows drawn uniformly with replacement into *out, charged to the limiter.
  void Draw(int64_t n, Transitions* out) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const ReplayBufferOptions options_;
  mutable absl::Mutex mu_;
  Transitions storage_ ABSL_GUARDED_BY(mu_);  // capacity rows
  int64_t size_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t next_ ABSL_GUARDED_BY(mu_) = 0;
  RateLimiter limiter_ ABSL_GUARDED_BY(mu_);
  common::Random random_ ABSL_GUARDED_BY(mu_);
  int64_t rejected_chunks_ ABSL_GUARDED_BY(mu_) = 0;
  std::unordered_map<uint64_t, WriterPosition> writers_ ABSL_GUARDED_BY(mu_);
  std::deque<Waiting> waiting_ ABSL_GUARDED_BY(mu_);  // in arrival order
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace desac::replay
