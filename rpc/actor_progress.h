// The progress line of a remote actor, every log_every_ms, and while its
// thread is blocked (a write held by flow control, acknowledgements, a
// reconnect, the first weights) every kWaitLogEvery what it waits for and on
// whom: from a thread of its own, so that a blocked call cannot silence it.
#pragma once

#include <algorithm>
#include <chrono>
#include <optional>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "rpc/actor_calls.h"
#include "rpc/remote_actor.h"
#include "rpc/remote_policy_source.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// How often an actor says what it is blocked on.
inline constexpr auto kWaitLogEvery = std::chrono::seconds(5);

// Logs from construction to destruction. Thread-safe.
class ActorProgress {
 public:
  using Clock = std::chrono::steady_clock;

  ActorProgress(const RemoteActorOptions& o, const RemoteActorCounters& counters, const RemotePolicySource& policies,
                const Calls& calls)
      : o_(o), counters_(counters), policies_(policies), calls_(calls), thread_([this] { Loop(); }) {}
  ~ActorProgress() {
    {
      absl::MutexLock lock(&mu_);
      done_ = true;
    }
    thread_.join();
  }
  ActorProgress(const ActorProgress&) = delete;
  ActorProgress& operator=(const ActorProgress&) = delete;

 private:
  void Loop() {
    const auto log_every = std::chrono::milliseconds(o_.log_every_ms);
    Clock::time_point logged_at = Clock::now(), next_log = logged_at + log_every;
    int64_t logged_steps = counters_.env_steps.load();
    Clock::time_point next_wait_line = Clock::time_point::max();
    Clock::time_point seen_since = Clock::time_point::min();  // of the block last seen; min: none
    while (true) {
      const Clock::time_point wake = std::min(next_log, std::min(next_wait_line, Clock::now() + kPoll));
      {
        absl::MutexLock lock(&mu_);
        if (mu_.AwaitWithTimeout(absl::Condition(&done_), absl::FromChrono(wake - Clock::now()))) return;
      }
      const Clock::time_point now = Clock::now();
      const std::optional<Calls::BlockedOn> blocked = calls_.blocked_on();
      if (!blocked) {
        next_wait_line = Clock::time_point::max();
        seen_since = Clock::time_point::min();
      } else if (seen_since != blocked->since) {
        seen_since = blocked->since;
        next_wait_line = blocked->since + kWaitLogEvery;
      }
      if (blocked && now >= next_wait_line) {
        spdlog::warn("actor {}: waiting {:.0f} s for {}", o_.core.id,
                     std::chrono::duration<double>(now - blocked->since).count(), blocked->what);
        next_wait_line += kWaitLogEvery;
      }
      if (now >= next_log) {
        const int64_t steps = counters_.env_steps.load();
        spdlog::info(
            "actor {}: {} env steps ({:.0f}/s), {} transitions stored by the replay ({} awaiting its "
            "acknowledgement), {} episodes, weights version {}, environment {}",
            o_.core.id, steps, (steps - logged_steps) / std::chrono::duration<double>(now - logged_at).count(),
            counters_.transitions_sent.load(), counters_.transitions_unacknowledged.load(), counters_.episodes.load(),
            counters_.policy_version.load(), policies_.applied_parameters());
        logged_steps = steps;
        logged_at = now;
        next_log = now + log_every;
      }
    }
  }

  // How soon a new block is noticed.
  static constexpr auto kPoll = std::chrono::milliseconds(200);

  const RemoteActorOptions& o_;
  const RemoteActorCounters& counters_;
  const RemotePolicySource& policies_;
  const Calls& calls_;
  absl::Mutex mu_;
  bool done_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;  // last: it reads the members above
};

}  // namespace desac::rpc
