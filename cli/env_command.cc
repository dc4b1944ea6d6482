// `desac env`: scripted rollouts of a bare environment (the radar's by default).
#include <cmath>
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "env/rollout.h"
#include "eval/evaluation.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct EnvFlags {
  std::string env = std::string(env::kRadar);
  std::string policy = "constant";
  float action = 0.0f;
  double heading_degrees = NAN;
  int64_t episodes = 1000;
  uint64_t seed = 1;
  float detection_scale = 9.0f;
  int threads = 1;
  bool json = false;
};

void PrintTable(const env::ScriptedRolloutOptions& options, const env::EpisodeStats& stats) {
  if (!env::IsRadar(options.env)) {
    std::cout << fmt::format(
        "{} episodes of {}, seed {}\n"
        "\n"
        "| return min | return mean | return max | return variance | length mean | timeout rate |\n"
        "| --- | --- | --- | --- | --- | --- |\n"
        "| {:.4f} | {:.4f} | {:.4f} | {:.4f} | {:.2f} | {:.4f} |\n",
        stats.episodes, options.env.name, options.seed, stats.returns.min, stats.returns.mean, stats.returns.max,
        stats.returns.variance, stats.length_mean, stats.timeout_rate());
    return;
  }
  const auto [lo, hi] = common::WilsonInterval(stats.detected, stats.episodes);
  std::cout << fmt::format(
      "{} episodes, detection scale {}, seed {}\n"
      "\n"
      "| detection rate | 95% interval | target rate | timeout rate |\n"
      "| --- | --- | --- | --- |\n"
      "| {:.4f} | [{:.4f}, {:.4f}] | {:.4f} | {:.4f} |\n"
      "\n"
      "| return min | return mean | return max | return variance | length mean |\n"
      "| --- | --- | --- | --- | --- |\n"
      "| {:.4f} | {:.4f} | {:.4f} | {:.4f} | {:.2f} |\n",
      stats.episodes, options.env.radar.detection_scale, options.seed, stats.detection_rate(), lo, hi,
      stats.target_rate(), stats.timeout_rate(), stats.returns.min, stats.returns.mean, stats.returns.max,
      stats.returns.variance, stats.length_mean);
}

int Run(const EnvFlags& flags, const CLI::App& app) {
  env::ScriptedRolloutOptions options;
  options.policy = flags.policy == "random" ? env::ScriptedPolicy::kRandom : env::ScriptedPolicy::kConstant;
  if (options.policy == env::ScriptedPolicy::kRandom && app.count("--action") > 0) {
    return ReportError("env", absl::InvalidArgumentError("--action applies to --policy constant only"));
  }
  options.action = flags.action;
  options.env.name = flags.env;
  if (!env::IsRadar(options.env)) {
    for (const char* flag : {"--heading", "--detection-scale"}) {
      if (app.count(flag) > 0) {
        return ReportError(
            "env", absl::InvalidArgumentError(fmt::format("{} is the radar's; env {} has none", flag, flags.env)));
      }
    }
  }
  if (!std::isnan(flags.heading_degrees)) {
    options.env.radar.start_heading = env::WrapAngle(flags.heading_degrees * M_PI / 180.0);
  }
  options.env.radar.detection_scale = flags.detection_scale;
  options.episodes = flags.episodes;
  options.seed = flags.seed;
  options.threads = flags.threads;
  absl::StatusOr<std::vector<env::EpisodeRecord>> records = env::RunScriptedEpisodes(options);
  if (!records.ok()) return ReportError("env", records.status());
  const env::EpisodeStats stats = env::SummarizeEpisodes(*records);
  if (flags.json) {
    const nlohmann::json out = eval::EpisodeStatsToJson(stats, env::IsRadar(options.env));
    std::cout << out.dump() << "\n";
  } else {
    PrintTable(options, stats);
  }
  return kExitOk;
}

}  // namespace

Subcommand AddEnvCommand(CLI::App& parent) {
  auto flags = std::make_shared<EnvFlags>();
  CLI::App* app =
      parent.add_subcommand("env", "Scripted rollouts of a bare environment, with ENV.md's outcome statistics");
  app->add_option("--env", flags->env, "The environment")->check(CLI::IsMember(env::EnvNames()))->capture_default_str();
  app->add_option("--policy", flags->policy, "Scripted policy")
      ->check(CLI::IsMember({"constant", "random"}))
      ->capture_default_str();
  app->add_option("--action", flags->action, "Action of the constant policy, in [-1, 1]")
      ->check(CLI::Range(-1.0f, 1.0f))
      ->capture_default_str();
  app->add_option("--heading", flags->heading_degrees,
                  "Fixed start heading in degrees (0 = north, -90 = west); default: random")
      ->check(CLI::Range(-1.0e6, 1.0e6));
  app->add_option("--episodes", flags->episodes, "Number of episodes")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}))
      ->capture_default_str();
  app->add_option("--seed", flags->seed, "Run seed")->capture_default_str();
  app->add_option("--detection-scale", flags->detection_scale, "sigma2 of the detection probability exp(-d^2 / sigma2)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--threads", flags->threads, "Worker threads (results do not depend on it)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app->add_flag("--json", flags->json, "Print one JSON object instead of a table");
  return {app, [flags, app] { return Run(*flags, *app); }};
}

}  // namespace desac::cli
