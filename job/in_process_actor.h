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

// Thread-safe as the board is.
class BoardPolicySource final : public actor::PolicySource {
 public:
  // `in_warmup` answers from the run's live env-step count, so one actor
  // thread's random-action steps do not depend on when the learner publishes.
  // Cancelled once `stop` is set.
  BoardPolicySource(const PolicyBoard& board, std::function<bool()> in_warmup, const std::atomic<bool>& stop)
      : board_(board), in_warmup_(std::move(in_warmup)), stop_(stop) {}

  absl::StatusOr<std::optional<actor::Policy>> Newest(int64_t applied) override;
  bool RandomActions(const actor::Policy&) override { return in_warmup_(); }

 private:
  const PolicyBoard& board_;
  const std::function<bool()> in_warmup_;
  const std::atomic<bool>& stop_;
};

// Thread-safe as the buffer is.
class ReplayBufferSink final : public actor::TransitionSink {
 public:
  explicit ReplayBufferSink(replay::ReplayBuffer& buffer) : buffer_(buffer) {}
  // Waits for the rate limiter without a deadline; Cancelled once the buffer closes.
  absl::Status Put(const replay::Transitions& chunk) override;

 private:
  replay::ReplayBuffer& buffer_;
};

// Hands each step's counts to a function (the trainer's ReportEpisodes).
class CallbackReporter final : public actor::EpisodeReporter {
 public:
  using Callback = std::function<void(int64_t, const std::vector<env::EpisodeRecord>&)>;
  explicit CallbackReporter(Callback callback) : callback_(std::move(callback)) {}
  void Record(int64_t env_steps, const std::vector<env::EpisodeRecord>& ended) override {
    callback_(env_steps, ended);
  }

 private:
  const Callback callback_;
};

}  // namespace desac::job
