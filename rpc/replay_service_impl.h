// The replay's RPC logic, shared by the files that implement it
// (replay_service.cc: the sampling calls and the server; insert_stream.cc:
// Insert streams). Not a public header: rpc/replay_service.h is.
#pragma once

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <functional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/auth.h"
#include "rpc/call_limit.h"
#include "rpc/convert.h"
#include "rpc/metrics.h"
#include "rpc/replay_service.h"

namespace desac::rpc {

// What a call does after a lock is released (gRPC may run the next reaction
// on the same thread).
using Reaction = std::function<void()>;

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

}  // namespace desac::rpc
