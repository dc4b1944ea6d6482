// The transitions of a remote actor: one long-lived Insert call to the
// replay, acknowledged, reopened with backoff and resending what was not
// acknowledged.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "actor/actor_loop.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/actor_calls.h"
#include "rpc/convert.h"
#include "rpc/reconnect.h"
#include "rpc/remote_actor.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {

// One long-lived Insert call, reopened with backoff. Chunks stay here until
// the replay acknowledges them stored and are resent, in order, on each new
// call; the replay keeps none twice. Put and Finish run on the actor's
// thread; a thread per call reads the acknowledgements. `replay` is any stub
// (a test's in-process fake).
class RemoteTransitionSink final : public actor::TransitionSink {
 public:
  using Clock = std::chrono::steady_clock;

  RemoteTransitionSink(const RemoteActorOptions& o, Calls& calls, RemoteActorCounters& counters,
                       std::unique_ptr<v1::ReplayService::StubInterface> replay)
      : o_(o),
        calls_(calls),
        counters_(counters),
        stub_(std::move(replay)),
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
    // From the first failed try of this chunk: the retries are one wait.
    std::optional<Clock::time_point> outage_since;
    std::string outage;
    while (true) {
      bool written;
      {
        Calls::Blocked blocked(
            calls_,
            outage_since ? outage
                         : fmt::format("replay {} to take a chunk (the stream's flow control holds the write: the "
                                       "replay is slow, frozen or out of reach)",
                                       o_.replay),
            outage_since.value_or(Clock::now()));
        // A new call resends everything unacknowledged, this chunk included.
        written = call_ == nullptr ? Open() : call_->stream->Write(message_);
      }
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
        if (!TooLarge(status)) return stop;
        return absl::FailedPreconditionError(
            fmt::format("{}; lower --chunk below the replay's --max-message-bytes", std::string(stop.message())));
      }
      outage_.Failed(status, o_.max_backoff_ms);
      if (!outage_since) {
        outage_since = Clock::now();
        outage = fmt::format("replay {} to come back ({}: {})", o_.replay, static_cast<int>(status.error_code()),
                             status.error_message());
      }
      Calls::Blocked blocked(calls_, outage, *outage_since);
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
    std::unique_ptr<grpc::ClientReaderWriterInterface<v1::TransitionChunk, v1::InsertAck>> stream;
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
    if (room()) return !call_->ended;
    // Said every kWaitLogEvery by the progress thread, so a frozen replay shows.
    Calls::Blocked blocked(
        calls_, fmt::format("replay {} to acknowledge {} chunks ({} bytes, over "
                            "--max-unacknowledged-bytes {})",
                            o_.replay, unacknowledged_.size(), unacknowledged_bytes_, o_.max_unacknowledged_bytes));
    mu_.Await(absl::Condition(&room));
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
  const std::unique_ptr<v1::ReplayService::StubInterface> stub_;
  OutageLog outage_;
  const uint64_t writer_;
  int64_t sequence_ = 0;
  v1::TransitionChunk message_;
  std::unique_ptr<Call> call_;  // the actor thread's; its `ended` under mu_
  absl::Mutex mu_;
  std::deque<Unacknowledged> unacknowledged_ ABSL_GUARDED_BY(mu_);
  int64_t unacknowledged_bytes_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace desac::rpc
