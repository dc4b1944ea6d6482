// Insert streams of the replay service (rpc/replay_service_impl.h).
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/convert.h"
#include "rpc/refused_call.h"
#include "rpc/replay_service_impl.h"
#include "rpc/status.h"

namespace desac::rpc {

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

grpc::ServerBidiReactor<v1::TransitionChunk, v1::InsertAck>* ReplayServiceImpl::Insert(
    grpc::CallbackServerContext* context) {
  if (grpc::Status s = Admit(*context); !s.ok()) {
    return new RefusedCall<grpc::ServerBidiReactor<v1::TransitionChunk, v1::InsertAck>>(s);
  }
  return new InsertStream(this);
}

}  // namespace desac::rpc
