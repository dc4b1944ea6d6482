#include "rpc/remote_actor.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <deque>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "actor/actor_loop.h"
#include "common/env_spec.h"
#include "common/random.h"
#include "desac.grpc.pb.h"
#include "env/registry.h"
#include "fmt/format.h"
#include "model/model_options.h"
#include "rpc/auth.h"
#include "rpc/convert.h"
#include "rpc/limits.h"
#include "rpc/reconnect.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {
namespace {

using Clock = std::chrono::steady_clock;
// How often an actor waiting for acknowledgements says so.
constexpr auto kWaitLogEvery = std::chrono::seconds(5);
// Episodes kept for the learner while it is unreachable; older ones are dropped.
constexpr size_t kMaxUnreportedEpisodes = 100'000;

// The open calls and waits of one actor, so that Stop() ends them all (an
// Insert may be blocked by a replay whose learner no longer samples).
// Thread-safe.
class Calls {
 public:
  void Halt() {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
    for (grpc::ClientContext* c : open_) c->TryCancel();
  }
  bool stopping() const {
    absl::MutexLock lock(&mu_);
    return stopping_;
  }
  // The run is to end after its current step, its calls still open (so the
  // replay can acknowledge the last chunks); Halt() follows.
  void Finishing() {
    absl::MutexLock lock(&mu_);
    finishing_ = true;
  }
  bool finishing() const {
    absl::MutexLock lock(&mu_);
    return finishing_ || stopping_;
  }
  // Registers a call for cancellation; false (not registered) if stopping.
  bool Open(grpc::ClientContext* context) {
    absl::MutexLock lock(&mu_);
    if (stopping_) return false;
    open_.push_back(context);
    return true;
  }
  void Close(grpc::ClientContext* context) {
    absl::MutexLock lock(&mu_);
    open_.erase(std::remove(open_.begin(), open_.end(), context), open_.end());
  }
  // Waits `delay` unless stopped first; false once stopping.
  bool Wait(std::chrono::milliseconds delay) {
    absl::MutexLock lock(&mu_);
    return !mu_.AwaitWithTimeout(absl::Condition(&stopping_), absl::FromChrono(delay));
  }

 private:
  mutable absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool finishing_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<grpc::ClientContext*> open_ ABSL_GUARDED_BY(mu_);
};

std::shared_ptr<grpc::Channel> Channel(const std::string& address, const RemoteActorOptions& o) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(o.max_message_bytes);
  args.SetMaxSendMessageSize(o.max_message_bytes);
  return MakeChannel(address, o.security, args);
}

// A random id, never 0: of this process's chunks for the replay, and of its
// weights stream for the learner.
uint64_t NewProcessId() {
  std::random_device device;
  const uint64_t seed = (uint64_t{device()} << 32) ^ device() ^
                        static_cast<uint64_t>(Clock::now().time_since_epoch().count()) ^
                        (static_cast<uint64_t>(getpid()) << 16);
  const uint64_t id = common::Mix64(seed);
  return id != 0 ? id : 1;
}

// The learner's publications, read by a thread of its own. Thread-safe.
class RemotePolicySource final : public actor::PolicySource {
 public:
  RemotePolicySource(const RemoteActorOptions& o, Calls& calls, RemoteActorCounters& counters,
                     const std::shared_ptr<grpc::Channel>& learner)
      : o_(o),
        calls_(calls),
        counters_(counters),
        stub_(v1::LearnerService::NewStub(learner)),
        instance_(NewProcessId()) {}

  // Reads the stream until the learner is done, the weights are unusable or
  // the actor stops; reconnects in between.
  void Subscribe() {
    OutageLog outage(fmt::format("actor {}", o_.core.id), "learner " + o_.learner);
    Backoff backoff(o_.first_backoff_ms, o_.max_backoff_ms);
    while (true) {
      grpc::ClientContext context;
      if (!calls_.Open(&context)) return;
      v1::WeightsRequest request;
      request.set_have_version(counters_.policy_version.load());
      request.set_actor_id(o_.core.id);
      request.set_instance(instance_);
      std::unique_ptr<grpc::ClientReader<v1::Weights>> reader = stub_->SubscribeWeights(&context, request);
      v1::Weights message;
      bool done = false, unusable = false;
      while (!done && !unusable && reader->Read(&message)) {
        outage.Succeeded();
        backoff.Reset();
        done = message.done();  // the final publication: nothing more to act with
        if (!done) unusable = !Store(message);
      }
      if (done || unusable) context.TryCancel();
      const grpc::Status status = reader->Finish();
      calls_.Close(&context);
      if (done) {
        // The run ends after its step; a run held up longer (by a full replay) is halted.
        spdlog::info("actor {}: the learner is done; stopping", o_.core.id);
        if (counters_.policy_version.load() < 0) {  // never acted: nothing to acknowledge
          calls_.Halt();
          return;
        }
        calls_.Finishing();
        if (calls_.Wait(std::chrono::milliseconds(o_.finish_wait_ms))) calls_.Halt();
        return;
      }
      if (unusable) {
        calls_.Halt();
        return;
      }
      if (calls_.stopping()) return;
      if (!Retryable(status)) {
        Fail(CallError("learner " + o_.learner, "the weights stream", status, o_.security.tls.ClientOn()));
        calls_.Halt();
        return;
      }
      outage.Failed(status, o_.max_backoff_ms);
      if (!calls_.Wait(backoff.Next())) return;
    }
  }

  // Blocks until the first publication: the network of the learner.
  // Cancelled if stopped first; FailedPrecondition for unusable weights.
  absl::StatusOr<model::NetworkOptions> WaitFirst() {
    spdlog::info("actor {}: waiting for weights from learner {}", o_.core.id, o_.learner);
    absl::MutexLock lock(&mu_);
    const auto arrived = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return !fatal_.ok() || latest_.serial > 0 || halted_;
    };
    mu_.Await(absl::Condition(&arrived));
    if (!fatal_.ok()) return fatal_;
    if (latest_.serial == 0) return absl::CancelledError("stopped");
    return network_;
  }
  // Ends WaitFirst() (after Calls::Halt()).
  void Halted() {
    absl::MutexLock lock(&mu_);
    halted_ = true;
  }

  absl::StatusOr<std::optional<actor::Policy>> Newest(int64_t applied) override {
    absl::MutexLock lock(&mu_);
    if (!fatal_.ok()) return fatal_;
    if (calls_.finishing()) return absl::CancelledError("stopping");
    if (latest_.serial == applied) return std::nullopt;
    counters_.policy_version.store(latest_.weights->version);
    if (latest_.env_parameters != applied_parameters_) {
      spdlog::info("actor {}: environment {} (curriculum stage {}) from weights version {}", o_.core.id,
                   EnvParametersText(latest_.env_parameters), latest_.curriculum_stage, latest_.weights->version);
      applied_parameters_ = latest_.env_parameters;
    }
    return latest_;
  }
  std::string applied_parameters() const {
    absl::MutexLock lock(&mu_);
    return EnvParametersText(applied_parameters_);
  }

 private:
  void Fail(absl::Status s) {
    absl::MutexLock lock(&mu_);
    fatal_ = std::move(s);
  }
  // Makes `message` the newest policy; false (and fatal_ set) if it is unusable.
  bool Store(const v1::Weights& message) {
    absl::StatusOr<model::WeightsSnapshot> weights = WeightsFromProto(message);
    absl::StatusOr<model::NetworkOptions> network = NetworkFromProto(message.network());
    absl::MutexLock lock(&mu_);
    if (!weights.ok() || !network.ok()) {
      fatal_ = absl::FailedPreconditionError(
          fmt::format("weights from learner {} unusable: {}", o_.learner,
                      std::string((weights.ok() ? network.status() : weights.status()).message())));
      return false;
    }
    if (latest_.serial > 0 && weights->version < latest_.weights->version) {
      // A learner restarted from an older checkpoint publishes above what it
      // published before (Learner::RaiseVersionsAbove); anything else is not
      // newer than what this actor holds.
      spdlog::warn("actor {}: ignoring weights version {}, older than the version {} it holds", o_.core.id,
                   weights->version, latest_.weights->version);
      return true;
    }
    if (latest_.serial == 0) network_ = *network;
    latest_.weights = std::make_shared<const model::WeightsSnapshot>(std::move(*weights));
    latest_.env_parameters = EnvParameters(message.env_parameters().begin(), message.env_parameters().end());
    latest_.curriculum_stage = message.curriculum_stage();
    latest_.random_actions = message.random_actions();
    latest_.evaluation.reset();
    if (message.has_evaluation()) {
      latest_.evaluation = actor::EvaluationRequest{message.evaluation().id(), message.evaluation().episodes(),
                                                    message.evaluation().seed()};
    }
    ++latest_.serial;
    return true;
  }

  const RemoteActorOptions& o_;
  Calls& calls_;
  RemoteActorCounters& counters_;
  const std::unique_ptr<v1::LearnerService::Stub> stub_;
  const uint64_t instance_;  // tells the learner a reconnect from a twin with this id
  mutable absl::Mutex mu_;
  actor::Policy latest_ ABSL_GUARDED_BY(mu_);
  model::NetworkOptions network_ ABSL_GUARDED_BY(mu_);  // of the first publication
  absl::Status fatal_ ABSL_GUARDED_BY(mu_);
  bool halted_ ABSL_GUARDED_BY(mu_) = false;
  EnvParameters applied_parameters_ ABSL_GUARDED_BY(mu_);
};

// One long-lived Insert call, reopened with backoff. Chunks stay here until
// the replay acknowledges them stored and are resent, in order, on each new
// call; the replay keeps none twice. Put and Finish run on the actor's
// thread; a thread per call reads the acknowledgements.
class RemoteTransitionSink final : public actor::TransitionSink {
 public:
  RemoteTransitionSink(const RemoteActorOptions& o, Calls& calls, RemoteActorCounters& counters)
      : o_(o),
        calls_(calls),
        counters_(counters),
        stub_(v1::ReplayService::NewStub(Channel(o.replay, o))),
        outage_(fmt::format("actor {}", o.core.id), "replay " + o.replay),
        writer_(NewProcessId()) {}
  ~RemoteTransitionSink() override {
    if (call_ != nullptr) {
      call_->context.TryCancel();
      (void)Close();
    }
  }

  absl::Status Put(const replay::Transitions& chunk) override {
    ToProto(chunk, &message_);
    message_.set_actor_id(o_.core.id);
    message_.set_writer(writer_);
    message_.set_sequence(++sequence_);
    {
      absl::MutexLock lock(&mu_);
      unacknowledged_.push_back({message_, chunk.size(), 0});
      unacknowledged_bytes_ += static_cast<int64_t>(message_.ByteSizeLong());
      counters_.transitions_unacknowledged.fetch_add(chunk.size());
    }
    Backoff backoff(o_.first_backoff_ms, o_.max_backoff_ms);
    while (true) {
      // A new call resends everything unacknowledged, this chunk included.
      const bool written = call_ == nullptr ? Open() : call_->stream->Write(message_);
      if (written && WaitForRoom()) {
        outage_.Succeeded();
        return absl::OkStatus();
      }
      const grpc::Status status = Close();
      if (calls_.stopping()) return absl::CancelledError("stopping");
      if (!Retryable(status)) {
        const absl::Status stop =
            CallError("replay " + o_.replay,
                      fmt::format("a chunk of {} transitions ({} bytes)", chunk.size(), message_.ByteSizeLong()),
                      status, o_.security.tls.ClientOn());
        if (status.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) return stop;
        return absl::FailedPreconditionError(
            fmt::format("{}; lower --chunk below the replay's --max-message-bytes", std::string(stop.message())));
      }
      outage_.Failed(status, o_.max_backoff_ms);
      if (!calls_.Wait(backoff.Next())) return absl::CancelledError("stopping");
    }
  }

  // Tells the replay this actor is done and gives it finish_wait_ms to
  // acknowledge the rest; what it has not by then is not counted as sent.
  void Finish() override {
    if (call_ != nullptr) {
      call_->stream->WritesDone();
      bool ended;
      {
        absl::MutexLock lock(&mu_);
        ended = mu_.AwaitWithTimeout(absl::Condition(&call_->ended), absl::Milliseconds(o_.finish_wait_ms));
      }
      if (!ended) call_->context.TryCancel();
      (void)Close();
    }
    absl::MutexLock lock(&mu_);
    if (!unacknowledged_.empty()) {
      int64_t rows = 0;
      for (const Unacknowledged& u : unacknowledged_) rows += u.rows - u.acknowledged;
      spdlog::warn("actor {}: {} chunks ({} transitions) not acknowledged by replay {}; not counted as sent",
                   o_.core.id, unacknowledged_.size(), rows, o_.replay);
    }
  }

 private:
  struct Unacknowledged {
    v1::TransitionChunk message;
    int64_t rows = 0, acknowledged = 0;
  };
  struct Call {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<v1::TransitionChunk, v1::InsertAck>> stream;
    std::thread reader;
    bool ended = false;  // guarded by the sink's mu_: the reader saw the call end
  };

  // A new call, with everything unacknowledged written on it; false if a write failed.
  bool Open() {
    call_ = std::make_unique<Call>();
    if (!calls_.Open(&call_->context)) {
      call_->context.TryCancel();  // stopping: the call ends at once
    }
    call_->stream = stub_->Insert(&call_->context);
    call_->reader = std::thread([this, call = call_.get()] {
      v1::InsertAck ack;
      while (call->stream->Read(&ack)) Acknowledge(ack);
      absl::MutexLock lock(&mu_);
      call->ended = true;
    });
    std::vector<v1::TransitionChunk> resend;
    {
      absl::MutexLock lock(&mu_);
      for (const Unacknowledged& u : unacknowledged_) resend.push_back(u.message);
    }
    for (const v1::TransitionChunk& m : resend) {
      if (!call_->stream->Write(m)) return false;
    }
    return true;
  }

  // The call's status, once its reader has seen it end.
  grpc::Status Close() {
    call_->reader.join();
    const grpc::Status status = call_->stream->Finish();
    calls_.Close(&call_->context);
    call_.reset();
    return status;
  }

  // Waits while more than max_unacknowledged_bytes are unacknowledged; false if the call ended.
  bool WaitForRoom() {
    absl::MutexLock lock(&mu_);
    const auto room = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return call_->ended || unacknowledged_bytes_ <= o_.max_unacknowledged_bytes;
    };
    // A wait of more than a few seconds is logged, so a frozen replay shows.
    const Clock::time_point start = Clock::now();
    while (!mu_.AwaitWithTimeout(absl::Condition(&room), absl::FromChrono(kWaitLogEvery))) {
      spdlog::warn(
          "actor {}: waiting {:.0f} s for replay {} to acknowledge {} chunks ({} bytes, over "
          "--max-unacknowledged-bytes {})",
          o_.core.id, std::chrono::duration<double>(Clock::now() - start).count(), o_.replay, unacknowledged_.size(),
          unacknowledged_bytes_, o_.max_unacknowledged_bytes);
    }
    return !call_->ended;
  }

  void Acknowledge(const v1::InsertAck& ack) {
    absl::MutexLock lock(&mu_);
    while (!unacknowledged_.empty()) {
      Unacknowledged& u = unacknowledged_.front();
      const int64_t sequence = u.message.sequence();
      if (sequence > ack.sequence()) break;
      const int64_t rows = sequence < ack.sequence() ? u.rows : std::min(ack.rows(), u.rows);
      counters_.transitions_sent.fetch_add(rows - u.acknowledged);
      counters_.transitions_unacknowledged.fetch_sub(rows - u.acknowledged);
      u.acknowledged = rows;
      if (rows < u.rows) break;
      counters_.chunks_sent.fetch_add(1);
      unacknowledged_bytes_ -= static_cast<int64_t>(u.message.ByteSizeLong());
      unacknowledged_.pop_front();
    }
  }

  const RemoteActorOptions& o_;
  Calls& calls_;
  RemoteActorCounters& counters_;
  const std::unique_ptr<v1::ReplayService::Stub> stub_;
  OutageLog outage_;
  const uint64_t writer_;
  int64_t sequence_ = 0;
  v1::TransitionChunk message_;
  std::unique_ptr<Call> call_;  // the actor thread's; its `ended` under mu_
  absl::Mutex mu_;
  std::deque<Unacknowledged> unacknowledged_ ABSL_GUARDED_BY(mu_);
  int64_t unacknowledged_bytes_ ABSL_GUARDED_BY(mu_) = 0;
};

// Episode reports every report_every_ms and a progress line every
// log_every_ms. Not thread-safe.
class RemoteReporter final : public actor::EpisodeReporter {
 public:
  RemoteReporter(const RemoteActorOptions& o, RemoteActorCounters& counters, const RemotePolicySource& policies,
                 const std::shared_ptr<grpc::Channel>& learner)
      : o_(o),
        counters_(counters),
        policies_(policies),
        stub_(v1::LearnerService::NewStub(learner)),
        outage_(fmt::format("actor {}", o.core.id), "learner " + o.learner + " (episode reports)") {}

  void Record(int64_t env_steps, const std::vector<env::EpisodeRecord>& ended) override {
    counters_.env_steps.fetch_add(env_steps);
    counters_.episodes.fetch_add(static_cast<int64_t>(ended.size()));
    unreported_steps_ += env_steps;
    unreported_.insert(unreported_.end(), ended.begin(), ended.end());
    const auto now = Clock::now();
    if (now >= next_report_) {
      Report();
      next_report_ = now + std::chrono::milliseconds(o_.report_every_ms);
    }
    if (now >= next_log_) Log(now);
  }
  void Finish() override { Report(); }

  // Sent at once, retried with backoff for up to kEvaluationReportPatience:
  // the learner waits for it (and gives up on its own deadline).
  void RecordEvaluation(int64_t id, const std::vector<env::EpisodeRecord>& episodes) override {
    v1::EpisodeReport report;
    ToProto(o_.core.id, /*env_steps=*/0, episodes, &report);
    report.set_evaluation_id(id);
    Backoff backoff(o_.first_backoff_ms, o_.max_backoff_ms);
    const auto give_up = Clock::now() + kEvaluationReportPatience;
    while (true) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + kUnaryCallDeadline);
      v1::ReportSummary summary;
      const grpc::Status status = stub_->ReportEpisodes(&context, report, &summary);
      if (status.ok()) {
        spdlog::info("actor {}: evaluation request {} answered ({} episodes)", o_.core.id, id, episodes.size());
        return;
      }
      if (!Retryable(status) || Clock::now() >= give_up) {
        spdlog::error("actor {}: the answer to evaluation request {} did not reach learner {}: {}", o_.core.id, id,
                      o_.learner, status.error_message());
        return;
      }
      std::this_thread::sleep_for(backoff.Next());
    }
  }

 private:
  // Best effort: what the learner does not get now goes with the next report.
  void Report() {
    if (unreported_steps_ == 0 && unreported_.empty()) return;
    v1::EpisodeReport report;
    ToProto(o_.core.id, unreported_steps_, unreported_, &report);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kUnaryCallDeadline);
    v1::ReportSummary summary;
    const grpc::Status status = stub_->ReportEpisodes(&context, report, &summary);
    if (status.ok() || status.error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
      if (!status.ok()) {
        spdlog::error("actor {}: learner refused an episode report: {}", o_.core.id, status.error_message());
      }
      outage_.Succeeded();
      unreported_steps_ = 0;
      unreported_.clear();
      return;
    }
    outage_.Failed(status, o_.report_every_ms);  // retried with the next report
    if (unreported_.size() > kMaxUnreportedEpisodes) {
      unreported_.erase(unreported_.begin(), unreported_.end() - kMaxUnreportedEpisodes);
    }
  }

  void Log(Clock::time_point now) {
    const int64_t steps = counters_.env_steps.load();
    spdlog::info(
        "actor {}: {} env steps ({:.0f}/s), {} transitions stored by the replay ({} awaiting its "
        "acknowledgement), {} episodes, weights version {}, environment {}",
        o_.core.id, steps, (steps - logged_steps_) / std::chrono::duration<double>(now - logged_at_).count(),
        counters_.transitions_sent.load(), counters_.transitions_unacknowledged.load(), counters_.episodes.load(),
        counters_.policy_version.load(), policies_.applied_parameters());
    logged_steps_ = steps;
    logged_at_ = now;
    next_log_ = now + std::chrono::milliseconds(o_.log_every_ms);
  }

  const RemoteActorOptions& o_;
  RemoteActorCounters& counters_;
  const RemotePolicySource& policies_;
  const std::unique_ptr<v1::LearnerService::Stub> stub_;
  OutageLog outage_;
  int64_t unreported_steps_ = 0;
  std::vector<env::EpisodeRecord> unreported_;
  Clock::time_point next_report_ = Clock::now(), logged_at_ = Clock::now();
  Clock::time_point next_log_ = logged_at_ + std::chrono::milliseconds(o_.log_every_ms);
  int64_t logged_steps_ = 0;
};

}  // namespace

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
      : learner(Channel(o.learner, o)),
        policies(o, calls, counters, learner),
        sink(o, calls, counters),
        reporter(o, counters, policies, learner) {}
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
