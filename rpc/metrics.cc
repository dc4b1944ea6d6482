#include "rpc/metrics.h"

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>
#include <httplib.h>
#include <prometheus/counter.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <chrono>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "fmt/format.h"
#include "rpc/http_server.h"

namespace desac::rpc {
namespace {

struct NamedField {
  std::string_view field;
  MetricName metric;
};

// Units in the names (Prometheus' conventions); the fields not listed need none.
const NamedField kLearnerNames[] = {
    {"updates", {"desac_learner_updates_total", true}},
    {"total_updates", {"desac_learner_planned_updates", false}},
    {"env_steps", {"desac_learner_env_steps_total", true}},
    {"replay_size", {"desac_learner_replay_size_transitions", false}},
    {"replay_capacity", {"desac_learner_replay_capacity_transitions", false}},
    {"epistemic_mean", {"desac_learner_epistemic_uncertainty_mean", false}},
    {"aleatoric_mean", {"desac_learner_aleatoric_uncertainty_mean", false}},
    {"episodes", {"desac_learner_episodes_total", true}},
    {"recent_detection_rate", {"desac_learner_recent_detection_ratio", false}},
    {"data_wait_share", {"desac_learner_data_wait_ratio", false}},
    {"policy_lag", {"desac_learner_policy_lag_updates", false}},
    {"skipped_updates", {"desac_learner_skipped_updates_total", true}},
    {"refused_batches", {"desac_learner_refused_batches_total", true}},
};

const NamedField kReplayNames[] = {
    {"inserted", {"desac_replay_inserted_transitions_total", true}},
    {"sampled", {"desac_replay_sampled_transitions_total", true}},
    {"rejected_chunks", {"desac_replay_rejected_chunks_total", true}},
    {"checkpoint_size", {"desac_replay_checkpoint_size_transitions", false}},
};

const NamedField kActorNames[] = {
    {"env_steps", {"desac_actor_env_steps_total", true}},
    {"episodes", {"desac_actor_episodes_total", true}},
    {"policy_version", {"desac_actor_policy_version", false}},
    {"chunks_sent", {"desac_actor_chunks_sent_total", true}},
    {"transitions_sent", {"desac_actor_transitions_sent_total", true}},
    {"transitions_unacknowledged", {"desac_actor_transitions_unacknowledged", false}},
};

template <size_t N>
MetricName NameOf(const NamedField (&names)[N], std::string_view prefix, std::string_view field) {
  for (const NamedField& n : names) {
    if (n.field == field) return n.metric;
  }
  return {fmt::format("{}{}", prefix, field), false};
}

template <typename T>
double ValueOf(const T& v) {
  if constexpr (std::is_same_v<T, bool>) {
    return v ? 1.0 : 0.0;
  } else if constexpr (std::is_arithmetic_v<T>) {
    return static_cast<double>(v);
  } else {
    return static_cast<double>(v.load());  // the actor's atomics
  }
}

// One family per field; a text field (the learner's algo) becomes a label of
// an info gauge that is always 1.
template <typename Fields>
void AppendFields(std::string_view info_name, MetricName (*name_of)(std::string_view), std::string_view what,
                  const Fields& fields, std::vector<prometheus::MetricFamily>* out) {
  fields([&](const char* field, const auto& value) {
    using T = std::decay_t<decltype(value)>;
    prometheus::MetricFamily family;
    prometheus::ClientMetric metric;
    if constexpr (std::is_same_v<T, std::string>) {
      family.name = std::string(info_name);
      family.help = fmt::format("Always 1; {}'s {} as a label", what, field);
      family.type = prometheus::MetricType::Gauge;
      metric.label.push_back({field, value});
      metric.gauge.value = 1;
    } else {
      const MetricName name = name_of(field);
      family.name = name.name;
      family.help = fmt::format("{}'s status field {}", what, field);
      family.type = name.counter ? prometheus::MetricType::Counter : prometheus::MetricType::Gauge;
      (name.counter ? metric.counter.value : metric.gauge.value) = ValueOf(value);
    }
    family.metric.push_back(std::move(metric));
    out->push_back(std::move(family));
  });
}

// The status sources, read at each scrape.
class StatusCollector {
 public:
  using Source = std::function<void(std::vector<prometheus::MetricFamily>*)>;

  void Add(Source source) {
    absl::MutexLock lock(&mu_);
    sources_.push_back(std::move(source));
  }

  // The sources run outside the lock: each takes its own server's locks.
  std::vector<prometheus::MetricFamily> Collect() const {
    std::vector<Source> sources;
    {
      absl::MutexLock lock(&mu_);
      sources = sources_;
    }
    std::vector<prometheus::MetricFamily> out;
    for (const Source& s : sources) s(&out);
    return out;
  }

 private:
  mutable absl::Mutex mu_;
  std::vector<Source> sources_ ABSL_GUARDED_BY(mu_);
};

const char* ReasonName(RefusedChunk reason) {
  switch (reason) {
    case RefusedChunk::kInvalid:
      return "invalid";
    case RefusedChunk::kInFlightBytes:
      return "in_flight_bytes";
    case RefusedChunk::kBadActorId:
      return "bad_actor_id";
  }
  return "unknown";
}

}  // namespace

MetricName LearnerMetricName(std::string_view field) { return NameOf(kLearnerNames, "desac_learner_", field); }
MetricName ReplayMetricName(std::string_view field) { return NameOf(kReplayNames, "desac_replay_", field); }
MetricName ActorMetricName(std::string_view field) { return NameOf(kActorNames, "desac_actor_", field); }

namespace {

// The call and refusal families, shared by the endpoint and the servers.
class Recorder final : public ServerMetrics, public std::enable_shared_from_this<Recorder> {
 public:
  Recorder() {
    for (RefusedChunk r : {RefusedChunk::kInvalid, RefusedChunk::kInFlightBytes, RefusedChunk::kBadActorId}) {
      refused_.Add({{"reason", ReasonName(r)}});  // 0 from the start, not absent
    }
  }

  const std::shared_ptr<prometheus::Registry>& registry() const { return registry_; }

  void CountRefusedChunk(RefusedChunk reason) override { refused_.Add({{"reason", ReasonName(reason)}}).Increment(); }
  void Instrument(grpc::ServerBuilder& builder) override;

  void Record(const std::string& service, const std::string& method, grpc::StatusCode code, double seconds) {
    static const prometheus::Histogram::BucketBoundaries kBuckets = {
        0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 60};
    handling_seconds_.Add({{"grpc_service", service}, {"grpc_method", method}}, kBuckets).Observe(seconds);
    handled_
        .Add({{"grpc_service", service},
              {"grpc_method", method},
              {"grpc_code", absl::StatusCodeToString(static_cast<absl::StatusCode>(code))}})
        .Increment();
  }

 private:
  std::shared_ptr<prometheus::Registry> registry_ = std::make_shared<prometheus::Registry>();
  prometheus::Family<prometheus::Histogram>& handling_seconds_ =
      prometheus::BuildHistogram()
          .Name("desac_grpc_server_handling_seconds")
          .Help("Seconds from a call's start to its status (for a stream, its lifetime), by method")
          .Register(*registry_);
  prometheus::Family<prometheus::Counter>& handled_ = prometheus::BuildCounter()
                                                          .Name("desac_grpc_server_handled_total")
                                                          .Help("Calls finished, by method and status code")
                                                          .Register(*registry_);
  prometheus::Family<prometheus::Counter>& refused_ =
      prometheus::BuildCounter()
          .Name("desac_replay_refused_chunks_total")
          .Help("Insert chunks refused, nothing of them inserted, by reason")
          .Register(*registry_);
};

// Times one call, from its creation to the status it sends (or, for a call
// that ends without one, its end, as CANCELLED).
class CallTimer final : public grpc::experimental::Interceptor {
 public:
  CallTimer(std::shared_ptr<Recorder> recorder, const char* full_method) : recorder_(std::move(recorder)) {
    // "/package.Service/Method"
    const std::string_view name(full_method == nullptr ? "" : full_method);
    const size_t slash = name.rfind('/');
    if (slash != std::string_view::npos && slash > 0) {
      service_ = std::string(name.substr(1, slash - 1));
      method_ = std::string(name.substr(slash + 1));
    } else {
      method_ = std::string(name);
    }
  }
  ~CallTimer() override {
    if (!recorded_) Record(grpc::StatusCode::CANCELLED);
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      Record(methods->GetSendStatus().error_code());
    }
    methods->Proceed();
  }

 private:
  void Record(grpc::StatusCode code) {
    recorded_ = true;
    const std::chrono::duration<double> seconds = std::chrono::steady_clock::now() - start_;
    recorder_->Record(service_, method_, code, seconds.count());
  }

  std::shared_ptr<Recorder> recorder_;
  std::string service_, method_;
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  bool recorded_ = false;
};

class CallTimerFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit CallTimerFactory(std::shared_ptr<Recorder> recorder) : recorder_(std::move(recorder)) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    return new CallTimer(recorder_, info->method());
  }

 private:
  std::shared_ptr<Recorder> recorder_;
};

void Recorder::Instrument(grpc::ServerBuilder& builder) {
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> creators;
  creators.push_back(std::make_unique<CallTimerFactory>(shared_from_this()));
  builder.experimental().SetInterceptorCreators(std::move(creators));
}

}  // namespace

struct Metrics::Impl {
  std::shared_ptr<Recorder> recorder = std::make_shared<Recorder>();
  StatusCollector status;
  std::unique_ptr<HttpServer> http;  // last: it stops before what it reads goes

  std::string Scrape() const {
    std::vector<prometheus::MetricFamily> families = recorder->registry()->Collect();
    for (prometheus::MetricFamily& f : status.Collect()) families.push_back(std::move(f));
    return prometheus::TextSerializer().Serialize(families);
  }
};

absl::StatusOr<std::unique_ptr<Metrics>> Metrics::Start(const std::string& listen) {
  auto impl = std::make_unique<Impl>();
  Impl* self = impl.get();
  absl::StatusOr<std::unique_ptr<HttpServer>> http = HttpServer::Start("metrics", listen, [self](httplib::Server& s) {
    s.Get("/metrics", [self](const httplib::Request&, httplib::Response& response) {
      response.set_content(self->Scrape(), "text/plain; version=0.0.4; charset=utf-8");
    });
  });
  if (!http.ok()) return http.status();
  impl->http = std::move(*http);
  return std::unique_ptr<Metrics>(new Metrics(std::move(impl)));
}

Metrics::Metrics(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Metrics::~Metrics() {
  // No scrape may read the sources (owned by the caller) once this returns.
  impl_->http.reset();
}

int Metrics::port() const { return impl_->http->port(); }

void Metrics::ExposeLearner(std::function<job::TrainStatus()> status) {
  impl_->status.Add([status = std::move(status)](std::vector<prometheus::MetricFamily>* out) {
    const job::TrainStatus s = status();
    AppendFields(
        "desac_learner_info", LearnerMetricName, "LearnerService.GetStatus",
        [&](auto&& f) { job::ForEachStatusField(s, f); }, out);
  });
}

void Metrics::ExposeReplay(std::function<replay::ReplayInfo()> info) {
  impl_->status.Add([info = std::move(info)](std::vector<prometheus::MetricFamily>* out) {
    const replay::ReplayInfo i = info();
    AppendFields(
        "desac_replay_info", ReplayMetricName, "ReplayService.Info",
        [&](auto&& f) { replay::ForEachReplayInfoField(i, f); }, out);
  });
}

void Metrics::ExposeActor(const RemoteActorCounters* counters) {
  impl_->status.Add([counters](std::vector<prometheus::MetricFamily>* out) {
    AppendFields(
        "desac_actor_info", ActorMetricName, "The actor", [&](auto&& f) { ForEachActorCounter(*counters, f); }, out);
  });
}

std::shared_ptr<ServerMetrics> Metrics::server_metrics() const { return impl_->recorder; }

}  // namespace desac::rpc
