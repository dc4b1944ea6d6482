#include "rpc/replay_service.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <functional>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/call_limit.h"
#include "rpc/convert.h"
#include "rpc/limits.h"
#include "rpc/metrics.h"
#include "rpc/refused_call.h"
#include "rpc/server_start.h"
#include "rpc/status.h"

namespace desac::rpc {
namespace {

// What a call does after a lock is released (gRPC may run the next reaction
// on the same thread).
using Reaction = std::function<void()>;

}  // namespace

class InsertStream;

// The RPC logic on gRPC's callback API: an adapter from reactors to the
// buffer's request queue. A call the rate limiter holds back waits there,
// without a thread, until the buffer lets it go on, its client cancels or its
// deadline passes (gRPC cancels it). The buffer outlives it. Thread-safe.
class ReplayServiceImpl final : public v1::ReplayService::CallbackService {
 public:
  // `checkpointer` (null: none) outlives it.
  ReplayServiceImpl(replay::ReplayBuffer* buffer, const replay::ReplayCheckpointer* checkpointer,
                    const ReplayServerOptions& options)
      : buffer_(buffer),
        checkpointer_(checkpointer),
        options_(options),
        gate_(options.security.token, "replay"),
        calls_("replay", options.max_calls) {}

  grpc::ServerBidiReactor<v1::TransitionChunk, v1::InsertAck>* Insert(grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* Sample(grpc::CallbackServerContext* context, const v1::SampleRequest* request,
                                   v1::TransitionChunk* batch) override;
  grpc::ServerWriteReactor<v1::TransitionChunk>* SampleStream(grpc::CallbackServerContext* context,
                                                              const v1::SampleRequest* request) override;
  grpc::ServerUnaryReactor* Info(grpc::CallbackServerContext* context, const v1::InfoRequest*,
                                 v1::ReplayInfo* out) override {
    grpc::Status admitted = gate_.Admit(*context);
    if (admitted.ok()) ToProto(Info(), out);
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(admitted);
    return reactor;
  }

  // The buffer's, and the newest checkpoint's.
  replay::ReplayInfo Info() const {
    replay::ReplayInfo info = buffer_->Info();
    if (checkpointer_ != nullptr) {
      const replay::ReplayCheckpointState c = checkpointer_->state();
      info.checkpoint_size = c.size;
      info.checkpoint_age_seconds = c.age_seconds;
    }
    return info;
  }
  replay::ReplayBuffer& buffer() const { return *buffer_; }

  // Insert streams, for the acknowledgements of a checkpoint.
  void Opened(InsertStream* s) {
    absl::MutexLock lock(&streams_mu_);
    streams_.push_back(s);
  }
  void Closed(InsertStream* s) {
    absl::MutexLock lock(&streams_mu_);
    streams_.erase(std::find(streams_.begin(), streams_.end(), s));
  }
  // A checkpoint holding the first `inserted` transitions is on disk.
  void Stored(int64_t inserted);
  // Acknowledge rows once a checkpoint holds them, not once in memory.
  bool durable() const { return checkpointer_ != nullptr; }

  // The token, then a free slot among max_calls (Release it in OnDone).
  grpc::Status Admit(const grpc::ServerContextBase& context) {
    grpc::Status s = gate_.Admit(context);
    return s.ok() ? calls_.Take() : s;
  }
  void Release() { calls_.Release(); }

  // Chunk bytes in hand over every Insert stream: OK and counted, or
  // RESOURCE_EXHAUSTED and nothing counted beyond max_in_flight_bytes.
  grpc::Status ChargeInFlight(int64_t bytes, int64_t chunk) {
    const int64_t held = in_flight_bytes_.fetch_add(bytes) + bytes;
    if (held <= options_.max_in_flight_bytes) return grpc::Status::OK;
    in_flight_bytes_.fetch_sub(bytes);
    Refused(RefusedChunk::kInFlightBytes);
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        fmt::format("chunk {} refused, nothing of it inserted: with its {} bytes the replay would hold "
                                    "{} bytes of chunks waiting to go in, above its limit (--max-in-flight-bytes {})",
                                    chunk, bytes, held, options_.max_in_flight_bytes));
  }
  void ReleaseInFlight(int64_t bytes) { in_flight_bytes_.fetch_sub(bytes); }

  void Refused(RefusedChunk reason) {
    if (options_.metrics != nullptr) options_.metrics->CountRefusedChunk(reason);
  }

  grpc::Status CheckBatchSize(int32_t n) const {
    if (n >= 1 && n <= options_.max_batch_size) return grpc::Status::OK;
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        fmt::format("batch_size must be in [1, {}], got {}", options_.max_batch_size, n));
  }

 private:
  replay::ReplayBuffer* const buffer_;
  const replay::ReplayCheckpointer* const checkpointer_;
  const ReplayServerOptions options_;
  std::atomic<int64_t> in_flight_bytes_{0};
  TokenGate gate_;
  CallLimit calls_;
  absl::Mutex streams_mu_;
  std::vector<InsertStream*> streams_ ABSL_GUARDED_BY(streams_mu_);
};

namespace {

// A call whose batch waits in the buffer's queue; cancelled while queued, it
// finishes at once.
template <typename Reactor>
class SamplingCall : public Reactor {
 public:
  SamplingCall(ReplayServiceImpl* service, int64_t batch_size)
      : service_(service), request_{batch_size, &batch_, [this](const absl::Status& s) { Sampled(s); }} {}
  void OnCancel() override {
    if (service_->buffer().Withdraw(&request_)) this->Finish(grpc::Status::CANCELLED);
  }
  void OnDone() override {
    service_->Release();
    delete this;
  }
  void Enqueue() { service_->buffer().Enqueue(&request_); }

 protected:
  // The request's end: OK with batch_, or why not.
  virtual void Sampled(const absl::Status& s) = 0;

  ReplayServiceImpl* const service_;
  replay::Transitions batch_;
  replay::SampleRequest request_;
};

}  // namespace

// One Insert stream: each chunk goes in whole (as the limiter allows) before
// the next is read, so the stream's flow-control window holds the actor back.
// A chunk is acknowledged once all of it is in and stored: at once, or with a checkpoint
// folder once a checkpoint holds it. After the client's last chunk the call
// ends when everything it inserted is acknowledged (or it is cancelled). It
// finishes only with no read, chunk or write of its outstanding, so that no
// reaction runs on a finished call.
class InsertStream final : public grpc::ServerBidiReactor<v1::TransitionChunk, v1::InsertAck> {
 public:
  explicit InsertStream(ReplayServiceImpl* service)
      : service_(service),
        durable_(service->durable()),
        request_{&chunk_, {}, [this](const absl::Status& s, const replay::InsertProgress& p) { Inserted(s, p); }, {}} {
    service_->Opened(this);
    StartRead(&message_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the client is done writing, or gone
      ReaderDone();
      End(grpc::Status::OK, /*after_acks=*/true);
      return;
    }
    ++chunks_;
    if (message_.actor_id() < 0) {
      service_->Refused(RefusedChunk::kBadActorId);
      ReaderDone();
      End(ToGrpc(absl::InvalidArgumentError(fmt::format("chunk {} refused, nothing of it inserted: actor_id must be "
                                                        ">= 0, got {}",
                                                        chunks_ - 1, message_.actor_id()))),
          /*after_acks=*/false);
      return;
    }
    const int64_t bytes = static_cast<int64_t>(message_.ByteSizeLong());
    if (const grpc::Status charged = service_->ChargeInFlight(bytes, chunks_ - 1); !charged.ok()) {
      ReaderDone();
      End(charged, /*after_acks=*/false);
      return;
    }
    held_bytes_.store(bytes);
    chunk_ = FromProto(message_);
    // A chunk without a writer is acknowledged by its place in this stream.
    request_.id = {message_.writer(), message_.writer() != 0 ? message_.sequence() : chunks_};
    service_->buffer().Enqueue(&request_);  // writer 0: no id, every call inserts
  }
  // The chunk's end in the buffer's queue.
  void Inserted(const absl::Status& s, const replay::InsertProgress& p) {
    if (p.rows > 0 || s.ok()) Progress({p.inserted, request_.id.sequence, p.rows})();
    if (s.ok()) {
      ReleaseHeld();
      StartRead(&message_);
      return;
    }
    ReaderDone();
    if (absl::IsInvalidArgument(s)) {
      service_->Refused(RefusedChunk::kInvalid);
      End(ToGrpc(absl::InvalidArgumentError(
              fmt::format("chunk {} refused, nothing of it inserted: {}", chunks_ - 1, std::string(s.message())))),
          /*after_acks=*/false);
    } else {
      End(ToGrpc(s), /*after_acks=*/false);
    }
  }

  // The checkpoint holding the first `inserted` transitions is on disk.
  Reaction Stored(int64_t inserted) {
    absl::MutexLock lock(&mu_);
    while (!unstored_.empty() && unstored_.front().inserted <= inserted) {
      ready_ = unstored_.front();
      unstored_.pop_front();
    }
    return Pump();
  }

  void OnWriteDone(bool ok) override {
    Reaction next;
    {
      absl::MutexLock lock(&mu_);
      writing_ = false;
      if (!ok && !end_) end_ = {grpc::Status::CANCELLED, false};
      next = Pump();
    }
    next();
  }
  // Queued, the call ends here; otherwise a read, a write or a reaction of
  // its is on its way, fails, and ends it (finishing now could run that
  // reaction on a finished call).
  void OnCancel() override {
    const bool queued = service_->buffer().Withdraw(&request_);
    Reaction next = [] {};
    {
      absl::MutexLock lock(&mu_);
      cancelled_ = true;
      // An end that waited for acknowledgements (the client had closed its
      // side) comes now: no checkpoint may ever come, and no one reads them.
      if (end_ && end_->after_acks) {
        end_->after_acks = false;
        next = Pump();
      }
    }
    next();
    if (queued) {
      ReaderDone();
      End(grpc::Status::CANCELLED, /*after_acks=*/false);
    }
  }
  void OnDone() override {
    service_->Closed(this);
    service_->Release();
    delete this;
  }

 private:
  // Rows of chunk `sequence` stored once the buffer has inserted `inserted` in all.
  struct Mark {
    int64_t inserted = 0, sequence = 0, rows = 0;
  };
  struct Ending {
    grpc::Status status;
    bool after_acks;  // once every inserted row is acknowledged
  };

  // No read outstanding and no chunk in hand any more.
  void ReaderDone() {
    ReleaseHeld();
    absl::MutexLock lock(&mu_);
    reading_ = false;
  }
  void ReleaseHeld() { service_->ReleaseInFlight(held_bytes_.exchange(0)); }
  Reaction Progress(const Mark& m) {
    absl::MutexLock lock(&mu_);
    if (!durable_) {
      ready_ = m;
    } else if (!unstored_.empty() && unstored_.back().sequence == m.sequence) {
      unstored_.back() = m;
    } else {
      unstored_.push_back(m);
    }
    return Pump();
  }
  void End(const grpc::Status& status, bool after_acks) {
    Reaction next;
    {
      absl::MutexLock lock(&mu_);
      // A cancelled client reads no more acknowledgements.
      if (!end_) end_ = Ending{status, after_acks && !cancelled_};
      next = Pump();
    }
    next();
  }
  // The next write or the Finish, once the last write is done; what to run
  // after the lock (a no-op if nothing).
  Reaction Pump() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_ || writing_) return [] {};
    if (ready_.sequence > sent_.sequence || (ready_.sequence == sent_.sequence && ready_.rows > sent_.rows)) {
      writing_ = true;
      sent_ = ready_;
      ack_.set_sequence(ready_.sequence);
      ack_.set_rows(ready_.rows);
      return [this] { StartWrite(&ack_); };
    }
    if (end_ && !reading_ && (!end_->after_acks || unstored_.empty())) {
      finished_ = true;
      return [this, status = end_->status] { Finish(status); };
    }
    return [] {};
  }

  ReplayServiceImpl* const service_;
  const bool durable_;
  v1::TransitionChunk message_;
  replay::Transitions chunk_;
  replay::InsertRequest request_;       // of chunk_, in the buffer's queue
  int64_t chunks_ = 0;                  // read so far
  std::atomic<int64_t> held_bytes_{0};  // of the chunk in hand, charged to the service
  absl::Mutex mu_;
  std::deque<Mark> unstored_ ABSL_GUARDED_BY(mu_);               // inserted, not yet in a checkpoint
  Mark ready_ ABSL_GUARDED_BY(mu_), sent_ ABSL_GUARDED_BY(mu_);  // newest acknowledgeable, newest sent
  v1::InsertAck ack_;                                            // the write in flight
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool reading_ ABSL_GUARDED_BY(mu_) = true;  // a read outstanding or its chunk in hand
  std::optional<Ending> end_ ABSL_GUARDED_BY(mu_);
};

void ReplayServiceImpl::Stored(int64_t inserted) {
  std::vector<Reaction> reactions;
  {
    absl::MutexLock lock(&streams_mu_);
    for (InsertStream* s : streams_) reactions.push_back(s->Stored(inserted));
  }
  for (Reaction& r : reactions) r();
}

namespace {

// One SampleStream: a batch, once the limiter allows it, after each write
// completed (backpressure), until the client cancels.
class SampleWriter final : public SamplingCall<grpc::ServerWriteReactor<v1::TransitionChunk>> {
 public:
  using SamplingCall::SamplingCall;

  void OnWriteDone(bool ok) override {
    if (!ok) {  // the client is gone: its batch was never delivered
      service_->buffer().ReturnSamples(request_.n);
      Finish(grpc::Status::CANCELLED);
      return;
    }
    Enqueue();
  }

 private:
  void Sampled(const absl::Status& s) override {
    if (!s.ok()) {
      Finish(ToGrpc(s));
      return;
    }
    ToProto(batch_, &message_);
    StartWrite(&message_);
  }

  v1::TransitionChunk message_;
};

// One Sample call: a batch once the limiter allows it, or the caller's
// deadline (DEADLINE_EXCEEDED from gRPC).
class SampleOnce final : public SamplingCall<grpc::ServerUnaryReactor> {
 public:
  SampleOnce(ReplayServiceImpl* service, int64_t batch_size, v1::TransitionChunk* out)
      : SamplingCall(service, batch_size), out_(out) {}

 private:
  void Sampled(const absl::Status& s) override {
    if (s.ok()) ToProto(batch_, out_);
    Finish(ToGrpc(s));
  }

  v1::TransitionChunk* const out_;
};

}  // namespace

grpc::ServerBidiReactor<v1::TransitionChunk, v1::InsertAck>* ReplayServiceImpl::Insert(
    grpc::CallbackServerContext* context) {
  if (grpc::Status s = Admit(*context); !s.ok()) {
    return new RefusedCall<grpc::ServerBidiReactor<v1::TransitionChunk, v1::InsertAck>>(s);
  }
  return new InsertStream(this);
}

grpc::ServerUnaryReactor* ReplayServiceImpl::Sample(grpc::CallbackServerContext* context,
                                                    const v1::SampleRequest* request, v1::TransitionChunk* batch) {
  grpc::Status s = Admit(*context);
  if (s.ok() && !(s = CheckBatchSize(request->batch_size())).ok()) Release();
  if (!s.ok()) {
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    reactor->Finish(s);
    return reactor;
  }
  auto* call = new SampleOnce(this, request->batch_size(), batch);
  call->Enqueue();
  return call;
}

grpc::ServerWriteReactor<v1::TransitionChunk>* ReplayServiceImpl::SampleStream(grpc::CallbackServerContext* context,
                                                                               const v1::SampleRequest* request) {
  grpc::Status s = Admit(*context);
  if (s.ok() && !(s = CheckBatchSize(request->batch_size())).ok()) Release();
  if (!s.ok()) return new RefusedCall<grpc::ServerWriteReactor<v1::TransitionChunk>>(s);
  auto* stream = new SampleWriter(this, request->batch_size());
  stream->Enqueue();
  return stream;
}

absl::Status ReplayServerOptions::Validate() const {
  if (auto s = buffer.Validate(); !s.ok()) return s;
  if (!checkpoint.dir.empty()) {
    if (auto s = checkpoint.Validate(); !s.ok()) return s;
  }
  if (listen.empty() || listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("listen address '{}' is not host:port", listen));
  }
  if (max_in_flight_bytes < max_message_bytes) {
    return absl::InvalidArgumentError(fmt::format("max_in_flight_bytes ({}) must be at least max_message_bytes ({})",
                                                  max_in_flight_bytes, max_message_bytes));
  }
  if (max_message_bytes < 1024 || max_batch_size < 1 || max_calls < 1 || keepalive_ms < 100 ||
      (stream_window_bytes != 0 && stream_window_bytes < 1024)) {
    return absl::InvalidArgumentError(
        "max_message_bytes (>= 1024), stream_window_bytes (0 or >= 1024), keepalive_ms (>= 100), "
        "max_batch_size "
        "and max_calls must be positive");
  }
  return absl::OkStatus();
}

ReplayServer::~ReplayServer() {
  if (server_ != nullptr) Stop();  // else a BuildAndStart that failed: nothing runs
}

absl::StatusOr<std::unique_ptr<ReplayServer>> ReplayServer::BuildAndStart(const ReplayServerOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  std::unique_ptr<ReplayServer> r(new ReplayServer());
  absl::StatusOr<std::unique_ptr<replay::ReplayBuffer>> buffer = replay::ReplayBuffer::Create(options.buffer);
  if (!buffer.ok()) return buffer.status();
  r->buffer_ = std::move(*buffer);
  if (!options.checkpoint.dir.empty()) {
    absl::StatusOr<std::unique_ptr<replay::ReplayCheckpointer>> c =
        replay::ReplayCheckpointer::Start(r->buffer_.get(), options.checkpoint);
    if (!c.ok()) return c.status();
    r->checkpointer_ = std::move(*c);
  }
  r->service_ = std::make_unique<ReplayServiceImpl>(r->buffer_.get(), r->checkpointer_.get(), options);
  // A small flow-control window (see stream_window_bytes); without the BDP
  // probe gRPC would grow it to megabytes.
  const auto window = [](grpc::ServerBuilder& builder, int bytes) {
    builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, bytes);
  };
  absl::StatusOr<StartedServer> started = StartServer(
      "replay", options.listen, options.security, options.max_message_bytes, options.keepalive_ms, r->service_.get(),
      options.metrics.get(), options.stream_window_bytes > 0 ? +window : nullptr, options.stream_window_bytes);
  if (!started.ok()) return started.status();
  r->server_ = std::move(started->server);
  r->port_ = started->port;
  if (r->checkpointer_ != nullptr) {
    r->checkpointer_->SetOnWritten([service = r->service_.get()](int64_t inserted) { service->Stored(inserted); });
  }
  return r;
}

void ReplayServer::Stop() {
  absl::call_once(stopped_, [this] {
    buffer_->Close();  // waiting calls end at once (CANCELLED)
    server_->Shutdown(std::chrono::system_clock::now() + kShutdownGrace);
    if (checkpointer_ != nullptr) checkpointer_->Stop();
  });
}

void ReplayServer::Wait() { server_->Wait(); }

replay::ReplayInfo ReplayServer::Info() const { return service_->Info(); }

}  // namespace desac::rpc
