// The replay server: the replay library behind gRPC (ReplayService of
// proto/desac.proto), with the standard health service and server reflection.
// A call the rate limiter holds back waits without a thread until the buffer
// lets it go on, its client cancels, or its deadline passes.
//
// ReplayServer is thread-safe; Stop() is idempotent and called by the destructor.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/base/call_once.h"
#include "absl/status/statusor.h"
#include "replay/checkpoint.h"
#include "replay/replay_buffer.h"
#include "rpc/auth.h"
#include "rpc/limits.h"

namespace grpc {
class Server;
}

namespace desac::rpc {

class ServerMetrics;

struct ReplayServerOptions {
  // host:port; port 0 picks a free one. Loopback unless told otherwise.
  std::string listen = "127.0.0.1:0";
  replay::ReplayBufferOptions buffer;
  // Restored at Start, written periodically and at Stop (dir empty: none).
  replay::ReplayCheckpointOptions checkpoint;
  // Largest message accepted or sent (a 1,024-transition chunk is ~50 KiB).
  int max_message_bytes = kDefaultMaxMessageBytes;
  // Bytes of chunks read and not yet inserted (those the rate limiter holds
  // back), over every Insert stream; a chunk beyond it is refused with
  // RESOURCE_EXHAUSTED. Actors' chunks are ~15 KiB, one per stream at a time.
  int64_t max_in_flight_bytes = int64_t{256} << 20;
  // HTTP/2 flow-control window of each Insert stream: what an actor may have
  // in flight beyond the chunk being inserted (~1,100 transitions). Bounded,
  // so that a rate-limited replay holds actors back within seconds; gRPC's
  // own window (0) grows to megabytes, and an actor then runs minutes ahead
  // of the limiter. It costs small chunks about half their insert rate
  // (docs/BENCHMARKS.md).
  int stream_window_bytes = 64 << 10;
  // Largest batch a Sample may ask for.
  int max_batch_size = 65'536;
  // Calls held open at once: Insert and SampleStream streams, and Sample
  // calls the rate limiter holds back; beyond it RESOURCE_EXHAUSTED.
  int max_calls = 256;
  // Idle connections are pinged after this long and dropped if silent as long again (StartServer).
  int keepalive_ms = 10'000;
  ServerSecurity security;
  // Where the server records its calls (and the replay its refused chunks); none if null.
  std::shared_ptr<ServerMetrics> metrics;

  absl::Status Validate() const;
};

class ReplayServiceImpl;

class ReplayServer {
 public:
  // A running server, or nothing: restores the checkpoint if there is one,
  // binds and starts serving. InvalidArgument for bad options or a checkpoint
  // that cannot be restored, Unavailable if the address cannot be bound.
  static absl::StatusOr<std::unique_ptr<ReplayServer>> BuildAndStart(const ReplayServerOptions& options);
  ~ReplayServer();
  ReplayServer(const ReplayServer&) = delete;
  ReplayServer& operator=(const ReplayServer&) = delete;

  // The bound port.
  int port() const { return port_; }
  // Closes the buffer (waking blocked calls), shuts gRPC down with a short
  // deadline, then writes the final checkpoint. Idempotent.
  void Stop();
  // Blocks until the server has shut down (after Stop() from another thread).
  void Wait();
  replay::ReplayInfo Info() const;

 private:
  ReplayServer() = default;

  // Set before BuildAndStart returns and never again, so read without a lock.
  std::unique_ptr<replay::ReplayBuffer> buffer_;
  std::unique_ptr<replay::ReplayCheckpointer> checkpointer_;  // if any
  std::unique_ptr<ReplayServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;  // after service_: goes first
  int port_ = 0;
  // Stop's work runs once; a concurrent Stop waits for it to finish (so the
  // caller may destroy the server after), without a lock held across the
  // buffer's completion callbacks, gRPC's shutdown and the checkpoint write.
  absl::once_flag stopped_;
};

}  // namespace desac::rpc
