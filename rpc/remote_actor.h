// The `desac actor` process: actor::Run with the remote policy source (the
// learner's SubscribeWeights stream; the newest applied between steps, never
// waited for after the first), the remote sink (one long-lived Insert call to
// the replay server) and the remote reporter (ReportEpisodes to the learner).
// Reconnects with backoff when a server is unavailable, and logs it. A chunk
// counts as sent once the replay acknowledges it stored; until then the actor
// keeps it and resends it on a new call, so a replay restart loses none.
//
// The parts, one a file, each taking its stub (tests give in-process fakes):
// RemotePolicySource (rpc/remote_policy_source.h), RemoteTransitionSink
// (rpc/remote_transition_sink.h), RemoteReporter (rpc/remote_reporter.h),
// sharing Calls (rpc/actor_calls.h). One concurrency model: gRPC's
// synchronous API, each stream read by one thread of its own (the weights
// subscriber; an Insert call's acknowledgement reader), unary calls on the
// actor's thread under the named deadlines of rpc/limits.h.
//
// Thread-safe: Stop() may be called from any thread while Run() runs.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "actor/actor_core.h"
#include "rpc/auth.h"
#include "rpc/limits.h"

namespace desac::rpc {

struct RemoteActorOptions {
  std::string replay = "127.0.0.1:50051";
  std::string learner = "127.0.0.1:50052";
  ClientSecurity security;  // token and TLS of every call
  // Id, K, seed (must equal the learner's for a run to match `desac train`),
  // environment and step cost; the network is the learner's.
  actor::ActorCoreOptions core;
  // Transitions per Insert message (a multiple of K is sent: the first
  // multiple at or above this).
  int chunk = 256;
  int report_every_ms = 250;  // episode reports to the learner
  int log_every_ms = 10'000;  // progress lines
  int first_backoff_ms = kReconnectFirstMs, max_backoff_ms = kReconnectMaxMs;
  int max_message_bytes = kDefaultMaxMessageBytes;
  // Chunks kept for the replay to acknowledge (with a checkpoint folder it
  // acknowledges at each checkpoint); beyond it the actor waits.
  int64_t max_unacknowledged_bytes = int64_t{256} << 20;
  // When the learner is done, how long the replay has to acknowledge the
  // rest (a replay whose limiter holds a chunk never will: no one samples).
  int finish_wait_ms = 2'000;
  // Environments made elsewhere (a Python one, python/desac): their spec and
  // a factory of core.envs of them, called once the learner's network is
  // known; core.env is then not used. Unset: the registry's core.env.
  struct ExternalEnvs {
    EnvSpec spec;
    std::function<absl::StatusOr<std::unique_ptr<env::BatchEnv>>()> make;
  };
  std::optional<ExternalEnvs> external_envs;

  // InvalidArgument also for a chunk whose message would exceed max_message_bytes.
  absl::Status Validate() const;
  // `chunk` rounded up to a multiple of K.
  int64_t TransitionsPerChunk() const;
  // The environments' spec: external_envs', else the registry's for core.env.
  EnvSpec Spec() const;
};

// Counters of a Run(), readable while it runs.
struct RemoteActorCounters {
  std::atomic<int64_t> env_steps{0}, episodes{0}, policy_version{-1};
  // Acknowledged by the replay as stored: whole chunks, and transitions.
  std::atomic<int64_t> chunks_sent{0}, transitions_sent{0};
  // Kept for resending, not yet acknowledged.
  std::atomic<int64_t> transitions_unacknowledged{0};
};

// Every counter once: f(name, counter).
template <typename Counters, typename F>
void ForEachActorCounter(Counters& c, F&& f) {
  f("env_steps", c.env_steps);
  f("episodes", c.episodes);
  f("policy_version", c.policy_version);
  f("chunks_sent", c.chunks_sent);
  f("transitions_sent", c.transitions_sent);
  f("transitions_unacknowledged", c.transitions_unacknowledged);
}

// An actor id from a replica's hostname: a StatefulSet pod's ordinal
// ("desac-actor-7" -> 7), so that its replicas never share one; otherwise a
// 31-bit FNV-1a hash of the name (compose replicas, named by container id),
// the same on every build.
int ActorIdFromHostname(std::string_view hostname);

class RemoteActor {
 public:
  explicit RemoteActor(const RemoteActorOptions& options);
  ~RemoteActor();

  // Acts until Stop() or until the learner says it is done (OK both ways).
  // Retries what can succeed later (rpc::Retryable: a server away or slow);
  // anything else ends the run with the server's code and what it refused:
  // InvalidArgument for bad options or a refused chunk, ResourceExhausted for
  // a chunk over the replay's message cap, FailedPrecondition if the
  // learner's weights do not fit or it refuses the weights stream.
  absl::Status Run();
  void Stop();
  const RemoteActorCounters& counters() const { return counters_; }

 private:
  struct Impl;
  const RemoteActorOptions options_;
  RemoteActorCounters counters_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::rpc
