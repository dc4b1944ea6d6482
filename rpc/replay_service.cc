#include "rpc/replay_service.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/convert.h"
#include "rpc/server_start.h"
#include "rpc/status.h"

namespace desac::rpc {

// The RPC logic; the buffer it serves outlives it. Thread-safe.
class ReplayServiceImpl final : public v1::ReplayService::Service {
 public:
  ReplayServiceImpl(replay::ReplayBuffer* buffer, const ReplayServerOptions& options)
      : buffer_(buffer), options_(options) {}

  grpc::Status Insert(grpc::ServerContext* context, grpc::ServerReader<v1::TransitionChunk>* reader,
                      v1::InsertSummary* summary) override {
    v1::TransitionChunk chunk;
    while (reader->Read(&chunk)) {
      const replay::Transitions t = FromProto(chunk);
      int64_t done = 0;
      while (true) {
        int64_t inserted = 0;
        const absl::Status s =
            buffer_->Insert(done == 0 ? t : t.Tail(done), WaitDeadline(context), &inserted);
        done += inserted;
        if (s.ok()) break;
        if (absl::IsInvalidArgument(s)) {
          return ToGrpc(absl::InvalidArgumentError(
              fmt::format("chunk {} refused, nothing of it inserted: {}", summary->chunks(), std::string(s.message()))));
        }
        if (context->IsCancelled()) return grpc::Status::CANCELLED;
        if (!absl::IsDeadlineExceeded(s) || PastCallDeadline(context)) return ToGrpc(s);
      }
      summary->set_chunks(summary->chunks() + 1);
      summary->set_transitions(summary->transitions() + t.size());
    }
    return grpc::Status::OK;
  }

  grpc::Status Sample(grpc::ServerContext* context, const v1::SampleRequest* request,
                      v1::TransitionChunk* batch) override {
    if (auto s = CheckBatchSize(request->batch_size()); !s.ok()) return s;
    replay::Transitions t;
    if (auto s = buffer_->Sample(request->batch_size(), &t, WaitDeadline(context)); !s.ok()) return ToGrpc(s);
    ToProto(t, batch);
    return grpc::Status::OK;
  }

  grpc::Status SampleStream(grpc::ServerContext* context, const v1::SampleRequest* request,
                            grpc::ServerWriter<v1::TransitionChunk>* writer) override {
    if (auto s = CheckBatchSize(request->batch_size()); !s.ok()) return s;
    replay::Transitions t;
    v1::TransitionChunk batch;
    while (!context->IsCancelled()) {
      const absl::Status s = buffer_->Sample(request->batch_size(), &t, WaitDeadline(context));
      if (absl::IsDeadlineExceeded(s) && !PastCallDeadline(context)) continue;
      if (!s.ok()) return ToGrpc(s);
      ToProto(t, &batch);
      // The next sample starts only after this write completed: backpressure.
      if (!writer->Write(batch)) return grpc::Status::CANCELLED;
    }
    return grpc::Status::CANCELLED;
  }

  grpc::Status Info(grpc::ServerContext*, const v1::InfoRequest*, v1::ReplayInfo* out) override {
    ToProto(buffer_->Info(), out);
    return grpc::Status::OK;
  }

 private:
  // The earlier of the caller's deadline and one wait slice: the synchronous
  // API tells a handler of a cancelled call only when asked (IsCancelled).
  replay::Clock::time_point WaitDeadline(grpc::ServerContext* context) const {
    const auto slice = replay::Clock::now() + std::chrono::milliseconds(std::min(options_.max_wait_ms, 200));
    const auto remaining = context->deadline() - std::chrono::system_clock::now();
    return std::min(slice, replay::Clock::now() + std::chrono::duration_cast<replay::Clock::duration>(remaining));
  }

  static bool PastCallDeadline(grpc::ServerContext* context) {
    return std::chrono::system_clock::now() >= context->deadline();
  }

  grpc::Status CheckBatchSize(int32_t n) const {
    if (n >= 1 && n <= options_.max_batch_size) return grpc::Status::OK;
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        fmt::format("batch_size must be in [1, {}], got {}", options_.max_batch_size, n));
  }

  replay::ReplayBuffer* const buffer_;
  const ReplayServerOptions options_;
};

absl::Status ReplayServerOptions::Validate() const {
  if (auto s = buffer.Validate(); !s.ok()) return s;
  if (listen.empty() || listen.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("listen address '{}' is not host:port", listen));
  }
  if (max_message_bytes < 1024 || max_wait_ms < 1 || max_batch_size < 1 ||
      (stream_window_bytes != 0 && stream_window_bytes < 1024)) {
    return absl::InvalidArgumentError(
        "max_message_bytes (>= 1024), stream_window_bytes (0 or >= 1024), max_wait_ms and max_batch_size "
        "must be positive");
  }
  return absl::OkStatus();
}

ReplayServer::ReplayServer() = default;
ReplayServer::~ReplayServer() { Stop(); }

absl::StatusOr<int> ReplayServer::Start(const ReplayServerOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  absl::MutexLock lock(&mu_);
  if (server_ != nullptr) return absl::FailedPreconditionError("replay server already started");
  absl::StatusOr<std::unique_ptr<replay::ReplayBuffer>> buffer = replay::ReplayBuffer::Create(options.buffer);
  if (!buffer.ok()) return buffer.status();
  buffer_ = std::move(*buffer);
  service_ = std::make_unique<ReplayServiceImpl>(buffer_.get(), options);
  // A small flow-control window (see stream_window_bytes); without the BDP
  // probe gRPC would grow it to megabytes.
  const auto window = [](grpc::ServerBuilder& builder, int bytes) {
    builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, bytes);
  };
  absl::StatusOr<StartedServer> started =
      StartServer("replay", options.listen, options.max_message_bytes, service_.get(),
                  options.stream_window_bytes > 0 ? +window : nullptr, options.stream_window_bytes);
  if (!started.ok()) return started.status();
  server_ = std::move(started->server);
  return started->port;
}

void ReplayServer::Stop() {
  absl::MutexLock lock(&mu_);
  if (stopped_ || server_ == nullptr) return;
  stopped_ = true;
  buffer_->Close();  // blocked Insert / Sample calls return at once
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

void ReplayServer::Wait() {
  grpc::Server* server;
  {
    absl::MutexLock lock(&mu_);
    server = server_.get();
  }
  if (server != nullptr) server->Wait();
}

replay::ReplayInfo ReplayServer::Info() const {
  return buffer_ ? buffer_->Info() : replay::ReplayInfo{};
}

}  // namespace desac::rpc
