// `desac replay`: the replay server of the distributed service.
#include <atomic>
#include <functional>
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "cli/metrics_flag.h"
#include "cli/security_flags.h"
#include "cli/signals.h"
#include "env/env_file.h"
#include "fmt/format.h"
#include "job/train_options.h"
#include "rpc/replay_service.h"
#include "spdlog/spdlog.h"

namespace desac::cli {
namespace {

struct ReplayFlags {
  rpc::ReplayServerOptions server;
  std::string preset;  // empty: the environment's default
  std::string env = std::string(env::kRadar);
  std::string env_spec;  // a spec file's environment instead of --env's
  std::string metrics_listen;
  SecurityFlags security;
};

// The buffer settings of the training preset of `env` (`name`, or the
// environment's default when empty), so that a distributed run's replay
// matches `desac train`'s; flags given explicitly (`given`) still win. Inserts
// must have the environment's sizes and hold what it can produce.
absl::Status ApplyPreset(const std::string& name, const env::EnvOptions& env,
                         const std::function<bool(const char*)>& given, rpc::ReplayServerOptions* o) {
  absl::StatusOr<job::TrainOptions> preset = job::PresetOptionsFor(name, env);
  if (!preset.ok()) return preset.status();
  const replay::ReplayBufferOptions r = preset->ReplayOptions();
  if (!given("--capacity")) o->buffer.capacity = r.capacity;
  if (!given("--samples-per-insert")) o->buffer.limiter.samples_per_insert = r.limiter.samples_per_insert;
  if (!given("--min-size")) o->buffer.limiter.min_size_to_sample = r.limiter.min_size_to_sample;
  if (!given("--error-buffer")) o->buffer.limiter.error_buffer = r.limiter.error_buffer;
  o->buffer.spec = r.spec;
  o->buffer.bounds = r.bounds;
  return absl::OkStatus();
}

int Run(ReplayFlags& f, const CLI::App& app) {
  absl::StatusOr<rpc::ServerSecurity> security = ServerSecurityOf(f.security);
  if (!security.ok()) return ReportError("replay", security.status());
  f.server.security = *security;
  const auto given = [&app](const char* flag) { return app.count(flag) > 0; };
  env::EnvOptions env;
  env.name = f.env;
  if (!f.env_spec.empty()) {
    absl::StatusOr<env::EnvOptions> spec = env::ReadEnvSpecFile(f.env_spec);
    if (!spec.ok()) return ReportError("replay", spec.status());
    env = std::move(*spec);
  }
  if (auto s = ApplyPreset(f.preset, env, given, &f.server); !s.ok()) return ReportError("replay", s);
  std::atomic<rpc::ReplayServer*> running{nullptr};
  StopOnSignal stop_on_signal([&] {
    if (rpc::ReplayServer* s = running.load()) s->Stop();
  });
  std::unique_ptr<rpc::ReplayServer> server;
  // After the server, so that it stops serving scrapes before the server goes.
  absl::StatusOr<std::unique_ptr<rpc::Metrics>> metrics = StartMetrics("replay", f.metrics_listen);
  if (!metrics.ok()) return ReportError("replay", metrics.status());
  if (*metrics != nullptr) f.server.metrics = (*metrics)->server_metrics();
  const rpc::ReplayServerOptions& options = f.server;
  absl::StatusOr<std::unique_ptr<rpc::ReplayServer>> built = rpc::ReplayServer::BuildAndStart(options);
  if (!built.ok()) return ReportError("replay", built.status());
  server = std::move(*built);
  if (*metrics != nullptr) (*metrics)->ExposeReplay([s = server.get()] { return s->Info(); });
  const int port = server->port();
  const std::string host = options.listen.substr(0, options.listen.rfind(':'));
  spdlog::info(
      "desac replay: listening on {}:{} (environment {}, capacity {}, samples per insert {}, "
      "min size {})",
      host, port, options.buffer.spec.name, options.buffer.capacity, options.buffer.limiter.samples_per_insert,
      options.buffer.limiter.min_size_to_sample);
  if (!options.checkpoint.dir.empty()) {
    const replay::ReplayInfo info = server->Info();
    spdlog::info("desac replay: checkpoints to {} every {} s; {}", options.checkpoint.dir,
                 options.checkpoint.every_seconds,
                 info.checkpoint_age_seconds >= 0
                     ? fmt::format("restored {} transitions ({} inserted in all)", info.size, info.inserted)
                     : std::string("none yet, starting empty"));
  }
  running.store(server.get());
  if (stop_on_signal.signal() != 0) server->Stop();
  server->Wait();
  running.store(nullptr);
  const replay::ReplayInfo info = server->Info();
  spdlog::info("desac replay: stopped; {} inserted, {} sampled, {} chunks refused", info.inserted, info.sampled,
               info.rejected_chunks);
  return kExitOk;
}

}  // namespace

Subcommand AddReplayCommand(CLI::App& parent) {
  auto f = std::make_shared<ReplayFlags>();
  rpc::ReplayServerOptions* o = &f->server;
  CLI::App* app = parent.add_subcommand("replay", "Serve the replay buffer over gRPC (ReplayService)");
  o->listen = "127.0.0.1:50051";  // where learner and actor look for it
  // The help shows the default preset's values.
  (void)ApplyPreset(
      f->preset, env::EnvOptions{}, [](const char*) { return false; }, o);
  app->add_option("--listen", o->listen, "host:port to bind (port 0 picks a free one)")->capture_default_str();
  app->add_option("--capacity", o->buffer.capacity, "Transitions kept")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}))
      ->capture_default_str();
  app->add_option("--samples-per-insert", o->buffer.limiter.samples_per_insert,
                  "Rate limiter: transitions sampled per transition inserted (0 = off)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app->add_option("--min-size", o->buffer.limiter.min_size_to_sample, "Transitions before the first sample")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}))
      ->capture_default_str();
  app->add_option("--error-buffer", o->buffer.limiter.error_buffer,
                  "Rate limiter: allowed drift, in sampled transitions")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app->add_option("--seed", o->buffer.seed, "Seed of the sampling stream")->capture_default_str();
  app->add_option("--max-message-bytes", o->max_message_bytes, "Largest gRPC message")
      ->check(CLI::Range(1024, 1 << 30))
      ->capture_default_str();
  app->add_option("--checkpoint-dir", o->checkpoint.dir,
                  "Folder of the replay's checkpoint: restored at start if there, written every --checkpoint-every-s "
                  "and at shutdown (default: none)");
  app->add_option("--checkpoint-every-s", o->checkpoint.every_seconds, "Seconds between checkpoints")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--preset", f->preset,
                  "Take capacity, rate limiter and minimum size from this train preset (the learner's --preset); "
                  "the flags above override it (default: the environment's, fast for the radar)")
      ->check(CLI::IsMember(job::PresetNames()));
  app->add_option("--env", f->env, "The environment whose transitions the replay holds")
      ->check(CLI::IsMember(env::EnvNames()))
      ->capture_default_str();
  app->add_option("--env-spec", f->env_spec,
                  "JSON spec of an environment the service has no C++ for (the learner's --env-spec; "
                  "docs/ENVIRONMENTS.md)")
      ->check(CLI::ExistingFile)
      ->excludes("--env");
  app->add_option("--max-in-flight-bytes", o->max_in_flight_bytes,
                  "Bytes of chunks held waiting to go in (the rate limiter holds them back), over every stream; "
                  "a chunk beyond it is refused with RESOURCE_EXHAUSTED")
      ->check(CLI::Range(int64_t{1024}, int64_t{1} << 40))
      ->capture_default_str();
  app->add_option("--max-calls", o->max_calls,
                  "Calls held open at once (Insert and SampleStream streams, waiting Samples); beyond it "
                  "RESOURCE_EXHAUSTED")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  app->add_option("--keepalive-ms", o->keepalive_ms,
                  "Ping connections idle this long; drop one silent as long again (a vanished client)")
      ->check(CLI::Range(100, 3'600'000))
      ->capture_default_str();
  AddServerSecurityFlags(app, &f->security);
  AddMetricsFlag(app, &f->metrics_listen);
  return {app, [f, app] { return Run(*f, *app); }};
}

}  // namespace desac::cli
