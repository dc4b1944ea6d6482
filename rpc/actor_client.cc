#include "rpc/actor_client.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include "actor/actor_core.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "model/agent.h"
#include "rpc/convert.h"
#include "rpc/reconnect.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {
namespace {

using Clock = std::chrono::steady_clock;
// Episodes kept for the learner while it is unreachable; older ones are dropped.
constexpr size_t kMaxUnreportedEpisodes = 100'000;

// A publication as the actor received it.
struct Received {
  model::WeightsSnapshot weights;
  model::NetworkOptions network;
  float detection_scale = 1.0f;
  int curriculum_stage = 0;
  bool random_actions = false;
};

}  // namespace

absl::Status RemoteActorOptions::Validate() const {
  for (const std::string* address : {&replay, &learner}) {
    if (address->empty() || address->find(':') == std::string::npos) {
      return absl::InvalidArgumentError(fmt::format("address '{}' is not host:port", *address));
    }
  }
  if (id < 0 || envs < 1 || chunk < 1 || report_every_ms < 1 || log_every_ms < 1 || first_backoff_ms < 1 ||
      max_backoff_ms < first_backoff_ms || max_message_bytes < 1024) {
    return absl::InvalidArgumentError(
        "actor: id >= 0; envs, chunk, report_every_ms, log_every_ms and backoffs > 0 "
        "(max_backoff_ms >= first_backoff_ms)");
  }
  if (!(env_step_cost_us >= 0.0)) {
    return absl::InvalidArgumentError(fmt::format("env_step_cost_us must be >= 0, got {}", env_step_cost_us));
  }
  return env.Validate();
}

struct RemoteActor::Impl {
  const RemoteActorOptions& o;
  RemoteActorCounters& counters;
  std::unique_ptr<v1::ReplayService::Stub> replay;
  std::unique_ptr<v1::LearnerService::Stub> learner;

  std::mutex mu;
  std::condition_variable changed;
  // Guarded by mu:
  std::shared_ptr<const Received> latest;
  int64_t latest_serial = 0;
  absl::Status fatal;
  bool stopping = false;
  std::vector<grpc::ClientContext*> open_calls;  // cancelled by Stop()

  // Of the Run() thread only:
  std::unique_ptr<grpc::ClientContext> insert_context;
  std::unique_ptr<grpc::ClientWriter<v1::TransitionChunk>> insert_writer;
  v1::InsertSummary insert_summary;
  OutageLog replay_log, report_log;
  int64_t unreported_steps = 0;
  std::vector<env::EpisodeRecord> unreported;

  Impl(const RemoteActorOptions& options, RemoteActorCounters& c)
      : o(options),
        counters(c),
        replay_log(fmt::format("actor {}", options.id), "replay " + options.replay),
        report_log(fmt::format("actor {}", options.id), "learner " + options.learner + " (episode reports)") {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(o.max_message_bytes);
    args.SetMaxSendMessageSize(o.max_message_bytes);
    replay = v1::ReplayService::NewStub(grpc::CreateCustomChannel(o.replay, grpc::InsecureChannelCredentials(), args));
    learner =
        v1::LearnerService::NewStub(grpc::CreateCustomChannel(o.learner, grpc::InsecureChannelCredentials(), args));
  }

  // Ends Run(): wakes every wait and cancels every open call (an Insert may
  // be blocked by a replay whose learner no longer samples).
  void Halt() {
    {
      std::lock_guard<std::mutex> lock(mu);
      stopping = true;
      for (grpc::ClientContext* c : open_calls) c->TryCancel();
    }
    changed.notify_all();
  }

  bool Stopping() {
    std::lock_guard<std::mutex> lock(mu);
    return stopping;
  }

  // Registers a call for cancellation; false (not registered) if stopping.
  bool Open(grpc::ClientContext* context) {
    std::lock_guard<std::mutex> lock(mu);
    if (stopping) return false;
    open_calls.push_back(context);
    return true;
  }
  void Close(grpc::ClientContext* context) {
    std::lock_guard<std::mutex> lock(mu);
    open_calls.erase(std::remove(open_calls.begin(), open_calls.end(), context), open_calls.end());
  }

  // Waits `delay` unless stopped first; false once stopping.
  bool Wait(std::chrono::milliseconds delay) {
    std::unique_lock<std::mutex> lock(mu);
    return !changed.wait_for(lock, delay, [&] { return stopping; });
  }

  void WeightsLoop() {
    OutageLog outage(fmt::format("actor {}", o.id), "learner " + o.learner);
    Backoff backoff(o.first_backoff_ms, o.max_backoff_ms);
    while (true) {
      grpc::ClientContext context;
      if (!Open(&context)) return;
      v1::WeightsRequest request;
      request.set_have_version(counters.policy_version.load());
      request.set_actor_id(o.id);
      std::unique_ptr<grpc::ClientReader<v1::Weights>> reader = learner->SubscribeWeights(&context, request);
      v1::Weights message;
      bool done = false, unusable = false;
      while (!done && !unusable && reader->Read(&message)) {
        outage.Succeeded();
        backoff.Reset();
        done = message.done();
        if (done) break;  // the final publication: nothing more to act with
        unusable = !Store(message);
      }
      if (done || unusable) context.TryCancel();
      const grpc::Status status = reader->Finish();
      Close(&context);
      if (done) spdlog::info("actor {}: the learner is done; stopping", o.id);
      if (done || unusable) {
        Halt();
        return;
      }
      if (Stopping()) return;
      outage.Failed(status, o.max_backoff_ms);
      if (!Wait(backoff.Next())) return;
    }
  }

  // Makes `message` the newest policy; false (and `fatal` set) if it is unusable.
  bool Store(const v1::Weights& message) {
    absl::StatusOr<model::WeightsSnapshot> weights = WeightsFromProto(message);
    absl::StatusOr<model::NetworkOptions> network = NetworkFromProto(message.network());
    std::lock_guard<std::mutex> lock(mu);
    if (!weights.ok() || !network.ok()) {
      fatal = absl::FailedPreconditionError(
          fmt::format("weights from learner {} unusable: {}", o.learner,
                      std::string((weights.ok() ? network.status() : weights.status()).message())));
      return false;
    }
    auto received = std::make_shared<Received>();
    received->weights = std::move(*weights);
    received->network = *network;
    received->detection_scale = message.detection_scale();
    received->curriculum_stage = message.curriculum_stage();
    received->random_actions = message.random_actions();
    latest = std::move(received);
    ++latest_serial;
    changed.notify_all();
    return true;
  }

  // Sends one chunk on the long-lived Insert call, reopening it with backoff
  // while the replay is unavailable. OK once sent or when stopping.
  absl::Status Send(const v1::TransitionChunk& chunk) {
    Backoff backoff(o.first_backoff_ms, o.max_backoff_ms);
    while (true) {
      if (insert_writer == nullptr) {
        insert_context = std::make_unique<grpc::ClientContext>();
        if (!Open(insert_context.get())) return absl::OkStatus();
        insert_writer = replay->Insert(insert_context.get(), &insert_summary);
      }
      if (insert_writer->Write(chunk)) {
        replay_log.Succeeded();
        counters.chunks_sent.fetch_add(1);
        return absl::OkStatus();
      }
      const grpc::Status status = insert_writer->Finish();
      Close(insert_context.get());
      insert_writer.reset();
      insert_context.reset();
      if (status.error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
        return absl::InvalidArgumentError(
            fmt::format("replay {} refused a chunk: {}", o.replay, status.error_message()));
      }
      if (Stopping()) return absl::OkStatus();
      replay_log.Failed(status, o.max_backoff_ms);
      if (!Wait(backoff.Next())) return absl::OkStatus();
    }
  }

  void FinishInsert() {
    if (insert_writer == nullptr) return;
    insert_writer->WritesDone();
    (void)insert_writer->Finish();
    Close(insert_context.get());
    insert_writer.reset();
    insert_context.reset();
  }

  // Best effort: what the learner does not get now is sent with the next report.
  void Report() {
    if (unreported_steps == 0 && unreported.empty()) return;
    v1::EpisodeReport report;
    ToProto(o.id, unreported_steps, unreported, &report);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    v1::ReportSummary summary;
    const grpc::Status status = learner->ReportEpisodes(&context, report, &summary);
    if (status.ok() || status.error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
      if (!status.ok()) spdlog::error("actor {}: learner refused an episode report: {}", o.id, status.error_message());
      report_log.Succeeded();
      unreported_steps = 0;
      unreported.clear();
      return;
    }
    report_log.Failed(status, o.report_every_ms);  // retried with the next report
    if (unreported.size() > kMaxUnreportedEpisodes) {
      unreported.erase(unreported.begin(), unreported.end() - kMaxUnreportedEpisodes);
    }
  }
};

RemoteActor::RemoteActor(const RemoteActorOptions& options)
    : options_(options), impl_(std::make_unique<Impl>(options_, counters_)) {}

RemoteActor::~RemoteActor() { Stop(); }

void RemoteActor::Stop() { impl_->Halt(); }

absl::Status RemoteActor::Run() {
  if (auto s = options_.Validate(); !s.ok()) return s;
  Impl& m = *impl_;
  const RemoteActorOptions& o = options_;
  model::SetTorchThreads(1);
  std::thread weights_thread(&Impl::WeightsLoop, &m);
  struct Joiner {
    RemoteActor* actor;
    std::thread& thread;
    ~Joiner() {
      actor->Stop();
      thread.join();
    }
  } joiner{this, weights_thread};

  std::shared_ptr<const Received> policy;
  {
    spdlog::info("actor {}: waiting for weights from learner {}", o.id, o.learner);
    std::unique_lock<std::mutex> lock(m.mu);
    m.changed.wait(lock, [&] { return m.stopping || !m.fatal.ok() || m.latest_serial > 0; });
    if (!m.fatal.ok()) return m.fatal;
    if (m.stopping) return absl::OkStatus();
    policy = m.latest;
  }
  actor::ActorCoreOptions core_options;
  core_options.network = policy->network;
  core_options.env = o.env;
  core_options.envs = o.envs;
  core_options.seed = o.seed;
  core_options.id = o.id;
  core_options.env_step_cost_us = o.env_step_cost_us;
  core_options.env_step_cost_sleeps = o.env_step_cost_sleeps;
  absl::StatusOr<std::unique_ptr<actor::ActorCore>> core = actor::ActorCore::Create(core_options);
  if (!core.ok()) return core.status();

  const int per_chunk = (o.chunk + o.envs - 1) / o.envs * o.envs;
  int64_t applied_serial = 0;
  float applied_scale = 0;
  bool random_actions = true;
  replay::Transitions pending;
  v1::TransitionChunk message;
  std::vector<env::EpisodeRecord> ended;
  const auto start = Clock::now();
  auto next_report = start, next_log = start + std::chrono::milliseconds(o.log_every_ms);
  int64_t logged_steps = 0;
  auto logged_at = start;
  while (true) {
    {
      std::lock_guard<std::mutex> lock(m.mu);
      if (!m.fatal.ok()) return m.fatal;
      if (m.stopping) break;
      if (m.latest_serial != applied_serial) {
        policy = m.latest;
        applied_serial = m.latest_serial;
      } else {
        policy.reset();
      }
    }
    if (policy) {
      if (auto s = (*core)->SetPolicy(policy->weights, policy->detection_scale); !s.ok()) {
        return absl::FailedPreconditionError(
            fmt::format("weights version {} from learner {}: {}", policy->weights.version, o.learner, std::string(s.message())));
      }
      random_actions = policy->random_actions;
      counters_.policy_version.store(policy->weights.version);
      if (policy->detection_scale != applied_scale) {
        spdlog::info("actor {}: detection scale {} (curriculum stage {}) from weights version {}", o.id,
                     policy->detection_scale, policy->curriculum_stage, policy->weights.version);
        applied_scale = policy->detection_scale;
      }
    }
    ended.clear();
    (*core)->Step(random_actions, &pending, &ended);
    counters_.env_steps.fetch_add(o.envs);
    counters_.episodes.fetch_add(static_cast<int64_t>(ended.size()));
    m.unreported_steps += o.envs;
    m.unreported.insert(m.unreported.end(), ended.begin(), ended.end());
    if (pending.size() >= per_chunk) {
      ToProto(pending, &message);
      message.set_actor_id(o.id);
      if (auto s = m.Send(message); !s.ok()) return s;
      pending.Clear();
    }
    const auto now = Clock::now();
    if (now >= next_report) {
      m.Report();
      next_report = now + std::chrono::milliseconds(o.report_every_ms);
    }
    if (now >= next_log) {
      const int64_t steps = counters_.env_steps.load();
      spdlog::info("actor {}: {} env steps ({:.0f}/s), {} chunks sent, {} episodes, weights version {}, "
                   "detection scale {}",
                   o.id, steps, (steps - logged_steps) / std::chrono::duration<double>(now - logged_at).count(),
                   counters_.chunks_sent.load(), counters_.episodes.load(), counters_.policy_version.load(),
                   applied_scale);
      logged_steps = steps;
      logged_at = now;
      next_log = now + std::chrono::milliseconds(o.log_every_ms);
    }
  }
  m.FinishInsert();
  m.Report();
  return absl::OkStatus();
}

}  // namespace desac::rpc
