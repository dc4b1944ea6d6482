// What the parts of a remote actor share: the open calls and waits that
// Stop() ends, the channel every call of theirs uses, and the random ids that
// tell the servers one actor process from another.
#pragma once

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "rpc/remote_actor.h"

namespace desac::rpc {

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

  // What the actor's thread is blocked on and since when, for the progress
  // thread (ActorProgress) to say while it lasts: "replay HOST:PORT to ...".
  struct BlockedOn {
    std::string what;
    std::chrono::steady_clock::time_point since;
  };
  // Marks the actor's thread blocked on `what` (since `since`: the retries
  // of one outage are one wait) until it goes out of scope. Not nested.
  class Blocked {
   public:
    Blocked(Calls& calls, std::string what,
            std::chrono::steady_clock::time_point since = std::chrono::steady_clock::now())
        : calls_(calls), serial_(calls.Block({std::move(what), since})) {}
    ~Blocked() { calls_.Unblock(serial_); }
    Blocked(const Blocked&) = delete;
    Blocked& operator=(const Blocked&) = delete;

   private:
    Calls& calls_;
    const int64_t serial_;
  };
  std::optional<BlockedOn> blocked_on() const {
    absl::MutexLock lock(&mu_);
    return blocked_on_;
  }

 private:
  int64_t Block(BlockedOn on) {
    absl::MutexLock lock(&mu_);
    blocked_on_ = std::move(on);
    return ++block_serial_;
  }
  void Unblock(int64_t serial) {
    absl::MutexLock lock(&mu_);
    if (serial == block_serial_) blocked_on_.reset();
  }

  mutable absl::Mutex mu_;
  std::optional<BlockedOn> blocked_on_ ABSL_GUARDED_BY(mu_);
  int64_t block_serial_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool finishing_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<grpc::ClientContext*> open_ ABSL_GUARDED_BY(mu_);
};

// A channel to `address` with the actor's security and message limits.
std::shared_ptr<grpc::Channel> ActorChannel(const std::string& address, const RemoteActorOptions& o);

// A random id, never 0: of this process's chunks for the replay, and of its
// weights stream for the learner.
uint64_t NewProcessId();

}  // namespace desac::rpc
