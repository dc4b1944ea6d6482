// The learner's side of a remote replay: batches from ReplayService.SampleStream
// kept in a prefetch queue, so an update never waits on a round trip, and the
// replay's Info polled in the background. Reconnects with backoff when the
// replay is unavailable, and logs it.
//
// Thread-safe (a replay::BatchSource).
#pragma once

#include <deque>
#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "replay/batch_source.h"
#include "rpc/auth.h"
#include "rpc/limits.h"

namespace grpc {
class ClientContext;
}

namespace desac::rpc {

struct RemoteSamplerOptions {
  std::string replay = "127.0.0.1:50051";
  ClientSecurity security;  // token and TLS of every call
  int batch_size = 256;
  // Batches held ready; one more is in flight on the stream.
  int prefetch = 4;
  // How often the replay's Info is fetched for Info().
  int info_every_ms = 500;
  // Reconnect waits double from the first to the last.
  int first_backoff_ms = kReconnectFirstMs, max_backoff_ms = kReconnectMaxMs;
  int max_message_bytes = kDefaultMaxMessageBytes;

  absl::Status Validate() const;
};

class RemoteSampler final : public replay::BatchSource {
 public:
  // Starts streaming at once; the replay need not be up yet.
  static absl::StatusOr<std::unique_ptr<RemoteSampler>> Create(const RemoteSamplerOptions& options);
  ~RemoteSampler() override;  // Close() and joins

  // n must be the batch size. FailedPrecondition if the replay refused the
  // stream for good (e.g. a batch size it does not allow).
  absl::Status Sample(int64_t n, replay::Transitions* out, replay::Clock::time_point deadline) override;
  void Close() override;
  replay::ReplayInfo Info() const override;
  std::string Name() const override { return "replay " + options_.replay; }
  // Blocks until the replay has answered a call (OK), refused one for good
  // (rpc::CallError's line, e.g. a wrong token) or
  // Close() was called (Cancelled). A learner waits here before it writes
  // anything, so a refused run leaves no run directory behind.
  absl::Status AwaitContact();

 private:
  explicit RemoteSampler(const RemoteSamplerOptions& options);
  void StreamLoop();
  void InfoLoop();
  // Waits up to `delay` unless closed first; false once closed.
  bool WaitUnlessClosed(std::chrono::milliseconds delay);
  // Records a call's outcome: contact on OK, fatal_ on a failure for good.
  // True if the loop that made it should go on.
  bool Record(const grpc::Status& status, const char* call);

  struct Channel;
  const RemoteSamplerOptions options_;
  std::unique_ptr<Channel> channel_;
  mutable absl::Mutex mu_;
  std::deque<replay::Transitions> ready_ ABSL_GUARDED_BY(mu_);
  replay::ReplayInfo info_ ABSL_GUARDED_BY(mu_);
  absl::Status fatal_ ABSL_GUARDED_BY(mu_);
  bool contacted_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  // The open SampleStream, to cancel.
  grpc::ClientContext* stream_context_ ABSL_GUARDED_BY(mu_) = nullptr;
  std::thread stream_thread_, info_thread_;
};

}  // namespace desac::rpc
