// What an actor thread of `desac train` plugs into actor::Run: policies from
// the job's PolicyBoard, transitions into the in-process replay buffer.
#pragma once

#include <atomic>
#include <functional>
#include <optional>

#include "actor/actor_loop.h"
#include "job/policy_board.h"
#include "replay/replay_buffer.h"

namespace desac::job {

// Transitions into the in-process buffer. Thread-safe as the buffer is.
class ReplayBufferSink final : public actor::TransitionSink {
 public:
  explicit ReplayBufferSink(replay::ReplayBuffer& buffer) : buffer_(buffer) {}
  // Waits for the rate limiter without a deadline; Cancelled once the buffer closes.
  absl::Status Put(const replay::Transitions& chunk) override;
  // Transitions the learner had sampled when the last Put's chunk was in.
  int64_t sampled_at_last_put() const { return sampled_.load(); }

 private:
  replay::ReplayBuffer& buffer_;
  std::atomic<int64_t> sampled_{0};
};

// The board's publications as one in-process actor sees them. Thread-safe
// as the board is.
//
// Reproducible: after a chunk whose last insert followed the learner's j-th
// sample, the actor acts with the newest publication of weights version <=
// first_version + j - 1 (made before that sample), never a later one that
// happens to be on the board already; and random actions follow the run's
// own env-step count. With a buffer that samples only when saturated
// (ReplayBufferOptions::sample_when_saturated), one actor's transitions then
// do not depend on thread timing.
class BoardPolicySource final : public actor::PolicySource {
 public:
  BoardPolicySource(const PolicyBoard& board, const ReplayBufferSink& sink, int64_t batch_size, int64_t first_version,
                    std::function<bool()> in_warmup, const std::atomic<bool>& stop)
      : board_(board),
        sink_(sink),
        batch_size_(batch_size),
        first_version_(first_version),
        in_warmup_(std::move(in_warmup)),
        stop_(stop) {}

  // Cancelled once `stop` is set.
  absl::StatusOr<std::optional<actor::Policy>> Newest(int64_t applied) override;
  bool RandomActions(const actor::Policy&) override { return in_warmup_(); }

 private:
  const PolicyBoard& board_;
  const ReplayBufferSink& sink_;
  const int64_t batch_size_, first_version_;
  const std::function<bool()> in_warmup_;
  const std::atomic<bool>& stop_;
};

// Hands each step's counts to a function (the trainer's ReportEpisodes),
// and an evaluation's episodes to another (its ReportEvaluation).
class CallbackReporter final : public actor::EpisodeReporter {
 public:
  // (env steps or evaluation id, episodes)
  using Callback = std::function<void(int64_t, const std::vector<env::EpisodeRecord>&)>;
  CallbackReporter(Callback steps, Callback evaluation)
      : steps_(std::move(steps)), evaluation_(std::move(evaluation)) {}
  absl::Status Record(int64_t env_steps, const std::vector<env::EpisodeRecord>& ended) override {
    steps_(env_steps, ended);
    return absl::OkStatus();
  }
  absl::Status RecordEvaluation(int64_t id, const std::vector<env::EpisodeRecord>& episodes) override {
    evaluation_(id, episodes);
    return absl::OkStatus();
  }

 private:
  const Callback steps_, evaluation_;
};

}  // namespace desac::job
