#include "rpc/remote_actor.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <charconv>
#include <limits>
#include <thread>

#include "actor/actor_loop.h"
#include "common/env_spec.h"
#include "desac.grpc.pb.h"
#include "env/registry.h"
#include "fmt/format.h"
#include "rpc/actor_calls.h"
#include "rpc/actor_progress.h"
#include "rpc/convert.h"
#include "rpc/remote_policy_source.h"
#include "rpc/remote_reporter.h"
#include "rpc/remote_transition_sink.h"

namespace desac::rpc {

int ActorIdFromHostname(std::string_view hostname) {
  const size_t dash = hostname.rfind('-');
  const std::string_view tail = dash == std::string_view::npos ? std::string_view() : hostname.substr(dash + 1);
  int ordinal = 0;
  if (!tail.empty() && tail.size() <= 9 &&
      std::all_of(tail.begin(), tail.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
      std::from_chars(tail.data(), tail.data() + tail.size(), ordinal).ec == std::errc()) {
    return ordinal;
  }
  uint64_t h = 14695981039346656037ULL;  // FNV-1a, 64 bit
  for (char c : hostname) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ULL;
  return static_cast<int>(h % 2147483647ULL);
}

EnvSpec RemoteActorOptions::Spec() const {
  if (external_envs) return external_envs->spec;
  absl::StatusOr<EnvSpec> spec = env::SpecOf(core.env);
  return spec.ok() ? *spec : EnvSpec{core.env.name, 0, 0};
}

int64_t RemoteActorOptions::TransitionsPerChunk() const {
  return (int64_t{chunk} + core.envs - 1) / core.envs * core.envs;
}

absl::Status RemoteActorOptions::Validate() const {
  for (const std::string* address : {&replay, &learner}) {
    if (address->empty() || address->find(':') == std::string::npos) {
      return absl::InvalidArgumentError(fmt::format("address '{}' is not host:port", *address));
    }
  }
  if (chunk < 1 || report_every_ms < 1 || log_every_ms < 1 || first_backoff_ms < 1 ||
      max_backoff_ms < first_backoff_ms || max_message_bytes < 1024 || max_unacknowledged_bytes < 1 ||
      finish_wait_ms < 0) {
    return absl::InvalidArgumentError(
        "actor: chunk, report_every_ms, log_every_ms, backoffs and max_unacknowledged_bytes > 0 "
        "(max_backoff_ms >= "
        "first_backoff_ms), finish_wait_ms >= 0");
  }
  if (auto s = core.ValidateAllButNetwork(/*registry_env=*/!external_envs); !s.ok()) return s;
  if (external_envs) {
    if (auto s = external_envs->spec.Validate(); !s.ok()) return s;
    if (!external_envs->make) return absl::InvalidArgumentError("actor: external_envs has no factory");
  }
  // A message the replay would refuse as too large is an error now, not
  // RESOURCE_EXHAUSTED at the first chunk: the largest chunk this actor can
  // send, measured by protobuf (every version and id at its widest varint).
  const EnvSpec spec = Spec();  // validated above
  const int64_t per_chunk = TransitionsPerChunk();
  replay::Transitions widest(spec);
  widest.Resize(per_chunk);
  std::fill(widest.terminated.begin(), widest.terminated.end(), 1);
  std::fill(widest.versions.begin(), widest.versions.end(), std::numeric_limits<int64_t>::max());
  v1::TransitionChunk message;
  ToProto(widest, &message);
  message.set_actor_id(std::numeric_limits<int32_t>::max());
  message.set_writer(std::numeric_limits<uint64_t>::max());
  message.set_sequence(std::numeric_limits<int64_t>::max());
  const int64_t bytes = static_cast<int64_t>(message.ByteSizeLong());
  if (bytes > max_message_bytes) {
    return absl::InvalidArgumentError(
        fmt::format("--chunk {} ({} transitions, a multiple of --envs) makes messages of up to {} bytes, over "
                    "--max-message-bytes {}",
                    chunk, per_chunk, bytes, max_message_bytes));
  }
  return absl::OkStatus();
}

struct RemoteActor::Impl {
  Calls calls;
  const std::shared_ptr<grpc::Channel> learner;  // weights stream and episode reports share it
  RemotePolicySource policies;
  RemoteTransitionSink sink;
  RemoteReporter reporter;

  Impl(const RemoteActorOptions& o, RemoteActorCounters& counters)
      : learner(ActorChannel(o.learner, o)),
        policies(o, calls, counters, v1::LearnerService::NewStub(learner)),
        sink(o, calls, counters, v1::ReplayService::NewStub(ActorChannel(o.replay, o))),
        reporter(o, calls, counters, v1::LearnerService::NewStub(learner)) {}
};

RemoteActor::RemoteActor(const RemoteActorOptions& options)
    : options_(options), impl_(std::make_unique<Impl>(options_, counters_)) {}

RemoteActor::~RemoteActor() { Stop(); }

void RemoteActor::Stop() {
  impl_->calls.Halt();
  impl_->policies.Halted();
}

absl::Status RemoteActor::Run() {
  if (auto s = options_.Validate(); !s.ok()) return s;
  const ActorProgress progress(options_, counters_, impl_->policies, impl_->calls);
  std::thread subscriber([this] {
    impl_->policies.Subscribe();
    impl_->policies.Halted();
  });
  struct Joiner {
    RemoteActor* actor;
    std::thread& thread;
    ~Joiner() {
      actor->Stop();
      thread.join();
    }
  } joiner{this, subscriber};

  absl::StatusOr<model::NetworkOptions> network = impl_->policies.WaitFirst();
  if (absl::IsCancelled(network.status())) return absl::OkStatus();
  if (!network.ok()) return network.status();
  actor::ActorCoreOptions core_options = options_.core;
  core_options.network = *network;
  absl::StatusOr<std::unique_ptr<actor::ActorCore>> core;
  if (options_.external_envs) {
    absl::StatusOr<std::unique_ptr<env::BatchEnv>> envs = options_.external_envs->make();
    if (!envs.ok()) return envs.status();
    core = actor::ActorCore::Create(core_options, std::move(*envs));
  } else {
    core = actor::ActorCore::Create(core_options);
  }
  if (!core.ok()) return core.status();
  return actor::Run(**core, impl_->policies, impl_->sink, impl_->reporter, options_.TransitionsPerChunk());
}

}  // namespace desac::rpc
