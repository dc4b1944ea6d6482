// A Prometheus scrape endpoint (GET /metrics, plain HTTP) for one process:
// the status of what runs in it, read at each scrape through the field lists
// every other reader uses (job::ForEachStatusField,
// replay::ForEachReplayInfoField, ForEachActorCounter), the gRPC calls its
// servers handle (a latency histogram and a count by status code per method)
// and the chunks a replay refused, by reason. docs/METRICS.md lists the names.
//
// Read-only and unauthenticated: bind it to loopback or to a network only the
// scraper reaches. Thread-safe.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "job/train_status.h"
#include "replay/batch_source.h"
#include "rpc/remote_actor.h"

namespace grpc {
class ServerBuilder;
}

namespace desac::rpc {

// Metric names from status field names: a field named here gets this name
// and type; any other becomes a gauge named prefix + field.
struct MetricName {
  std::string name;
  bool counter = false;
};
MetricName LearnerMetricName(std::string_view field);
MetricName ReplayMetricName(std::string_view field);
MetricName ActorMetricName(std::string_view field);

// Why a replay refused a chunk (the `reason` label of desac_replay_refused_chunks_total).
enum class RefusedChunk { kInvalid, kInFlightBytes, kBadActorId };

// What a server records about itself: its calls and the chunks it refused.
// Servers keep a shared_ptr to it, so it may outlive the Metrics that serves it.
class ServerMetrics {
 public:
  virtual ~ServerMetrics() = default;
  virtual void CountRefusedChunk(RefusedChunk reason) = 0;
  // Times every call of a server built with `builder`.
  virtual void Instrument(grpc::ServerBuilder& builder) = 0;
};

class Metrics {
 public:
  // Binds `listen` (host:port; port 0 picks a free one). Unavailable, naming
  // the address, if it cannot.
  static absl::StatusOr<std::unique_ptr<Metrics>> Start(const std::string& listen);
  ~Metrics();  // stops serving first
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  int port() const;

  // What the scrapes read; each callable must stay valid while this object
  // lives (destroy it before what they read).
  void ExposeLearner(std::function<job::TrainStatus()> status);
  void ExposeReplay(std::function<replay::ReplayInfo()> info);
  void ExposeActor(const RemoteActorCounters* counters);

  // For the servers of this process (their options' `metrics`).
  std::shared_ptr<ServerMetrics> server_metrics() const;

 private:
  struct Impl;
  explicit Metrics(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::rpc
