// The replay buffer: a fixed-capacity ring of transitions with uniform
// sampling, gated by a samples-per-insert rate limiter. Used in-process by
// `desac train` and wrapped by the replay server.
//
// Thread-safe: every public method may be called from any thread. Insert and
// Sample block while the rate limiter refuses, up to a deadline; Close() wakes
// them all.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>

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
  int64_t sequence = 0;  // 1, 2, ... in the writer's order
};

class ReplayBuffer final : public BatchSource {
 public:
  // InvalidArgument if `options` fail Validate().
  static absl::StatusOr<std::unique_ptr<ReplayBuffer>> Create(const ReplayBufferOptions& options);

  // Inserts the chunk in order, each transition once the limiter allows it.
  // InvalidArgument (nothing inserted) if its sizes are not the spec's or
  // ValidateTransitions fails;
  // DeadlineExceeded or Cancelled (Close) leave the first *inserted in.
  // *sampled_before: the transitions sampled so far when the last one went in.
  absl::Status Insert(const Transitions& chunk, Clock::time_point deadline, int64_t* inserted = nullptr,
                      int64_t* sampled_before = nullptr);
  // Replaces *out with n transitions drawn uniformly with replacement, once the
  // limiter allows it. DeadlineExceeded or Cancelled (Close) leave *out unchanged.
  absl::Status Sample(int64_t n, Transitions* out, Clock::time_point deadline) override;
  // The non-blocking forms, for callers that wait elsewhere (the replay
  // service's reactors). TryInsert inserts what the limiter lets in now of
  // the chunk from *done on (after any blocked Insert call), advancing *done:
  // OK once all of it is in, Unavailable while the limiter holds the rest;
  // InvalidArgument (nothing inserted) as Insert, checked when *done is 0.
  // TrySample: OK, or Unavailable where Sample would wait. Both: Cancelled once closed.
  // With an id, *done on return is the rows of the chunk the buffer holds,
  // whoever inserted them (this call, or an earlier one with the same id):
  // a chunk older than its writer's newest is held whole.
  absl::Status TryInsert(const Transitions& chunk, int64_t* done, const ChunkId& id = {});
  absl::Status TrySample(int64_t n, Transitions* out);
  // Takes back n sampled transitions that never reached their caller (a
  // stream whose write failed): the rate limiter counts them as not sampled.
  void ReturnSamples(int64_t n);
  // Wakes every waiter; later Insert and Sample calls return Cancelled. Idempotent.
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

  explicit ReplayBuffer(const ReplayBufferOptions& options);
  absl::Status CheckShape(const Transitions& chunk) const;
  absl::Status CheckChunk(const Transitions& chunk) const;
  void InsertRow(const Transitions& chunk, int64_t i) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  ReplayInfo InfoLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The writer's position, new if unknown.
  WriterPosition& Writer(uint64_t writer) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool MaySample(int64_t n) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // n rows drawn uniformly with replacement into *out, charged to the limiter.
  void Draw(int64_t n, Transitions* out) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Insert's body once the call holds `ticket` in the queue.
  absl::Status InsertInTurn(const Transitions& chunk, int64_t ticket, absl::Time until, int64_t* inserted,
                            int64_t* sampled_before) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const ReplayBufferOptions options_;
  // Blocked inserts and samples wait on conditions over the fields below,
  // which absl::Mutex re-checks whenever it is released.
  mutable absl::Mutex mu_;
  Transitions storage_ ABSL_GUARDED_BY(mu_);  // capacity rows
  int64_t size_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t next_ ABSL_GUARDED_BY(mu_) = 0;
  RateLimiter limiter_ ABSL_GUARDED_BY(mu_);
  common::Random random_ ABSL_GUARDED_BY(mu_);
  int64_t rejected_chunks_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t blocked_inserts_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t blocked_samples_ ABSL_GUARDED_BY(mu_) = 0;
  std::unordered_map<uint64_t, WriterPosition> writers_ ABSL_GUARDED_BY(mu_);
  // Tickets of the Insert calls, in arrival order.
  std::deque<int64_t> insert_queue_ ABSL_GUARDED_BY(mu_);
  int64_t next_ticket_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace desac::replay
