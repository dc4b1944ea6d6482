// `desac actor`: one actor process of the distributed service.
#include <unistd.h>

#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "cli/metrics_flag.h"
#include "cli/option_flags.h"
#include "cli/security_flags.h"
#include "cli/signals.h"
#include "env/radar_option_table.h"
#include "env/registry.h"
#include "fmt/format.h"
#include "rpc/remote_actor.h"
#include "spdlog/spdlog.h"

namespace desac::cli {
namespace {

struct ActorFlags {
  rpc::RemoteActorOptions actor;
  bool id_from_hostname = false;
  std::string cost_mode = "busy";
  std::string metrics_listen;
  SecurityFlags security;
  GivenFlags radar;  // the radar's option flags
};

// Replicas of one container or pod spec share their flags; their hostnames
// differ, and so must their env and policy streams.
int IdFromHostname() {
  char name[256] = {};
  gethostname(name, sizeof(name) - 1);
  return rpc::ActorIdFromHostname(name);
}

int Run(ActorFlags& f) {
  if (!env::IsRadar(f.actor.core.env) && !f.radar.empty()) {
    return ReportError("actor", absl::InvalidArgumentError(fmt::format("{} is the radar's; env {} has none",
                                                                       f.radar.begin()->first, f.actor.core.env.name)));
  }
  if (auto s = ApplyOptionFlags([&](auto&& visit) { env::ForEachEnvOption(f.actor.core.env.radar, visit); }, f.radar);
      !s.ok()) {
    return ReportError("actor", s);
  }
  absl::StatusOr<rpc::ClientSecurity> security = ClientSecurityOf(f.security);
  if (!security.ok()) return ReportError("actor", security.status());
  f.actor.security = *security;
  if (f.id_from_hostname) f.actor.core.id = IdFromHostname();
  f.actor.core.env_step_cost_sleeps = f.cost_mode == "sleep";
  const rpc::RemoteActorOptions& options = f.actor;
  StopTarget<rpc::RemoteActor> running;
  StopOnSignal stop_on_signal([&] { running.With([](rpc::RemoteActor& a) { a.Stop(); }); });
  if (auto s = options.Validate(); !s.ok()) return ReportError("actor", s);
  rpc::RemoteActor actor(options);
  absl::StatusOr<std::unique_ptr<rpc::Metrics>> metrics = StartMetrics("actor", f.metrics_listen);
  if (!metrics.ok()) return ReportError("actor", metrics.status());
  if (*metrics != nullptr) (*metrics)->ExposeActor(&actor.counters());
  spdlog::info("desac actor {}: {} envs, replay {}, learner {}, seed {}{}", options.core.id, options.core.envs,
               options.replay, options.learner, options.core.seed,
               options.core.env_step_cost_us > 0
                   ? fmt::format(", {} us {} per env step", options.core.env_step_cost_us, f.cost_mode)
                   : std::string());
  running.Set(&actor);
  if (stop_on_signal.signal() != 0) actor.Stop();
  const absl::Status status = actor.Run();
  running.Clear();
  const rpc::RemoteActorCounters& c = actor.counters();
  if (!status.ok()) {
    std::cerr << "desac actor " << options.core.id << ": error: " << status.message() << "\n";
    return kExitFailure;
  }
  spdlog::info(
      "desac actor {}: stopped; {} env steps, {} transitions stored by the replay ({} "
      "chunks), "
      "{} not acknowledged, {} episodes, last weights version {}",
      options.core.id, c.env_steps.load(), c.transitions_sent.load(), c.chunks_sent.load(),
      c.transitions_unacknowledged.load(), c.episodes.load(), c.policy_version.load());
  return kExitOk;
}

}  // namespace

Subcommand AddActorCommand(CLI::App& parent) {
  auto f = std::make_shared<ActorFlags>();
  rpc::RemoteActorOptions* o = &f->actor;
  CLI::App* app = parent.add_subcommand("actor",
                                        "Step K envs with the learner's policy and stream "
                                        "the transitions to the replay server");
  app->add_option("--env", o->core.env.name, "The environment to step (the learner's)")
      ->check(CLI::IsMember(env::EnvNames()))
      ->capture_default_str();
  app->add_option("--replay", o->replay, "host:port of the replay server")->capture_default_str();
  app->add_option("--learner", o->learner, "host:port of the learner")->capture_default_str();
  app->add_option("--id", o->core.id, "This actor's id (names its env and policy streams)")
      ->check(CLI::Range(0, 1'000'000))
      ->capture_default_str();
  app->add_option("--envs", o->core.envs, "Environments stepped together, K")
      ->check(CLI::Range(1, 65536))
      ->capture_default_str();
  app->add_option("--chunk", o->chunk, "Transitions per Insert message (rounded up to a multiple of K)")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  app->add_option("--max-message-bytes", o->max_message_bytes,
                  "Largest gRPC message; chunks must fit the replay's (its --max-message-bytes)")
      ->check(CLI::Range(1024, 1 << 30))
      ->capture_default_str();
  app->add_option("--max-unacknowledged-bytes", o->max_unacknowledged_bytes,
                  "Chunks kept until the replay acknowledges them stored (resent after a "
                  "reconnect); beyond it the "
                  "actor waits")
      ->check(CLI::Range(int64_t{1} << 16, int64_t{1} << 40))
      ->capture_default_str();
  app->add_option("--seed", o->core.seed, "The run's seed (the learner's, for results like desac train)")
      ->capture_default_str();
  app->add_option("--env-step-cost-us", o->core.env_step_cost_us,
                  "Microseconds added per env step, to emulate a costly simulator (see "
                  "--env-step-cost-mode)")
      ->check(CLI::Range(0.0, 1e7))
      ->capture_default_str();
  app->add_option("--env-step-cost-mode", f->cost_mode,
                  "busy: the cost takes a core (a simulator in this process); sleep: it does not")
      ->check(CLI::IsMember({"busy", "sleep"}))
      ->capture_default_str();
  app->add_option("--log-every-ms", o->log_every_ms, "Progress line interval")
      ->check(CLI::Range(1, 86'400'000))
      ->capture_default_str();
  app->add_flag("--id-from-hostname", f->id_from_hostname,
                "Derive the id from the hostname (for docker-compose --scale and Kubernetes replicas)")
      ->excludes("--id");
  AddOptionFlags(
      app,
      [](auto&& visit) {
        env::RadarEnvOptions e;
        env::ForEachEnvOption(e, visit);
      },
      [](const common::OptionInfo&) { return true; }, &f->radar);
  AddClientSecurityFlags(app, &f->security);
  AddMetricsFlag(app, &f->metrics_listen);
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
