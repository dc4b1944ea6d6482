#include "rpc/remote_sampler.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>

#include "common/deadline.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/auth.h"
#include "rpc/convert.h"
#include "rpc/limits.h"
#include "rpc/reconnect.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {
namespace {

// A transition on the wire: 12 floats, a bool and a varint version.
constexpr int kBytesPerTransition = 64;

}  // namespace

struct RemoteSampler::Channel {
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::ReplayService::Stub> stub;
};

absl::Status RemoteSamplerOptions::Validate() const {
  if (replay.empty() || replay.find(':') == std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("replay address '{}' is not host:port", replay));
  }
  if (batch_size < 1 || prefetch < 1 || info_every_ms < 1 || first_backoff_ms < 1 ||
      max_backoff_ms < first_backoff_ms || max_message_bytes < 1024) {
    return absl::InvalidArgumentError(
        "remote sampler: batch_size, prefetch, info_every_ms and backoffs must be positive "
        "(max_backoff_ms >= first_backoff_ms)");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<RemoteSampler>> RemoteSampler::Create(const RemoteSamplerOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  std::unique_ptr<RemoteSampler> sampler(new RemoteSampler(options));
  sampler->stream_thread_ = std::thread(&RemoteSampler::StreamLoop, sampler.get());
  sampler->info_thread_ = std::thread(&RemoteSampler::InfoLoop, sampler.get());
  return sampler;
}

RemoteSampler::RemoteSampler(const RemoteSamplerOptions& options)
    : options_(options), channel_(std::make_unique<Channel>()) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  // Room for about the prefetch queue in the stream's flow-control window:
  // gRPC's default would let the replay sample megabytes ahead, and the
  // learner train on batches drawn long before it needs them.
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES,
              std::max(16 << 10, options.prefetch * options.batch_size * kBytesPerTransition));
  channel_->channel = MakeChannel(options.replay, options.security, args);
  channel_->stub = v1::ReplayService::NewStub(channel_->channel);
}

RemoteSampler::~RemoteSampler() {
  Close();
  if (stream_thread_.joinable()) stream_thread_.join();
  if (info_thread_.joinable()) info_thread_.join();
}

absl::Status RemoteSampler::Sample(int64_t n, replay::Transitions* out, replay::Clock::time_point deadline) {
  if (n != options_.batch_size) {
    return absl::InvalidArgumentError(
        fmt::format("remote sampler serves batches of {}, asked for {}", options_.batch_size, n));
  }
  const absl::Time until = common::AbslDeadline(deadline);
  absl::MutexLock lock(&mu_);
  const auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || !fatal_.ok() || !ready_.empty(); };
  mu_.AwaitWithDeadline(absl::Condition(&ready), until);
  if (closed_) return absl::CancelledError("remote sampler closed");
  if (!fatal_.ok()) return fatal_;
  if (ready_.empty()) return absl::DeadlineExceededError("no batch from the replay yet");
  *out = std::move(ready_.front());
  ready_.pop_front();  // room for the stream thread
  return absl::OkStatus();
}

void RemoteSampler::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
  if (stream_context_ != nullptr) stream_context_->TryCancel();
}

absl::Status RemoteSampler::AwaitContact() {
  absl::MutexLock lock(&mu_);
  const auto settled = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || contacted_ || !fatal_.ok(); };
  mu_.Await(absl::Condition(&settled));
  if (!fatal_.ok()) return fatal_;
  if (closed_) return absl::CancelledError("remote sampler closed before the replay answered");
  return absl::OkStatus();
}

bool RemoteSampler::Record(const grpc::Status& status, const char* call) {
  absl::MutexLock lock(&mu_);
  if (status.ok()) {
    contacted_ = true;
    return !closed_;
  }
  if (closed_) return false;
  if (Retryable(status)) return true;
  if (fatal_.ok()) fatal_ = CallError("replay " + options_.replay, call, status, options_.security.tls.ClientOn());
  return false;
}

replay::ReplayInfo RemoteSampler::Info() const {
  absl::MutexLock lock(&mu_);
  return info_;
}

bool RemoteSampler::WaitUnlessClosed(std::chrono::milliseconds delay) {
  absl::MutexLock lock(&mu_);
  return !mu_.AwaitWithTimeout(absl::Condition(&closed_), absl::FromChrono(delay));
}

void RemoteSampler::StreamLoop() {
  v1::SampleRequest request;
  request.set_batch_size(options_.batch_size);
  Backoff backoff(options_.first_backoff_ms, options_.max_backoff_ms);
  OutageLog outage("learner", "replay " + options_.replay + " (sampling)");
  while (true) {
    grpc::ClientContext context;
    {
      absl::MutexLock lock(&mu_);
      if (closed_) return;
      stream_context_ = &context;
    }
    std::unique_ptr<grpc::ClientReader<v1::TransitionChunk>> reader = channel_->stub->SampleStream(&context, request);
    v1::TransitionChunk batch;
    while (reader->Read(&batch)) {
      Record(grpc::Status::OK, "");
      outage.Succeeded();
      backoff.Reset();
      replay::Transitions t = FromProto(batch);
      absl::MutexLock lock(&mu_);
      // Backpressure: the next Read starts only when the queue has room.
      const auto room = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return closed_ || static_cast<int>(ready_.size()) < options_.prefetch;
      };
      mu_.Await(absl::Condition(&room));
      if (closed_) break;
      ready_.push_back(std::move(t));
    }
    const grpc::Status status = reader->Finish();
    {
      absl::MutexLock lock(&mu_);
      stream_context_ = nullptr;
    }
    if (!Record(status, "the learner's sample stream")) return;
    outage.Failed(status, options_.max_backoff_ms);
    if (!WaitUnlessClosed(backoff.Next())) return;
  }
}

void RemoteSampler::InfoLoop() {
  do {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kUnaryCallDeadline);
    v1::ReplayInfo info;
    const grpc::Status status = channel_->stub->Info(&context, v1::InfoRequest{}, &info);
    if (status.ok()) {
      absl::MutexLock lock(&mu_);
      info_ = FromProto(info);
    }
    if (!Record(status, "the learner's Info call")) return;
  } while (WaitUnlessClosed(std::chrono::milliseconds(options_.info_every_ms)));
}

}  // namespace desac::rpc
