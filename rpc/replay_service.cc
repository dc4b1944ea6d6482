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
#include "rpc/replay_service_impl.h"
#include "rpc/server_start.h"
#include "rpc/status.h"

namespace desac::rpc {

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
