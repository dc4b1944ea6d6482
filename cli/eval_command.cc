// `desac eval`: the deterministic (or, with --stochastic, the sampled) policy of one or more checkpoints, with the
// paper's Table 1 statistics.
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/episode_flags.h"
#include "eval/evaluation.h"
#include "fmt/format.h"
#include "job/run_files.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct EvalFlags {
  std::vector<std::string> checkpoints;
  EpisodeFlags episodes;
  float start_x = 45.0f, start_y = 0.0f;
  double throttle = -1.0;
  std::string trigger = "uncertainty";
  std::string fallback = "hold";
  bool json = false;
  bool pool = false;
  bool stochastic = false;
};

std::string ThrottleText(const EvalFlags& f) {
  if (f.trigger == "random") return fmt::format("at random, probability {} a step", f.throttle);
  if (f.trigger == "distance") return fmt::format("radar nearer than {} nmi", f.throttle);
  return fmt::format("u_e > {}", f.throttle);
}

int Run(const EvalFlags& f, const CLI::App& app) {
  const bool throttled = app.count("--throttle") > 0;
  std::vector<std::pair<std::string, eval::EvalResult>> results;
  bool radar = true;
  for (const std::string& path : f.checkpoints) {
    eval::EvalOptions options;
    absl::StatusOr<env::EnvOptions> trained = job::TrainedEnvOptions(path);
    if (!trained.ok()) return ReportError("eval", trained.status());
    radar = radar && env::IsRadar(*trained);
    if (!env::IsRadar(*trained)) {
      for (const char* flag : {"--detection-scale", "--start-x", "--start-y"}) {
        if (app.count(flag) > 0) {
          return ReportError("eval", absl::InvalidArgumentError(fmt::format(
                                         "{} is the radar's; '{}' was trained in env {}", flag, path, trained->name)));
        }
      }
    }
    options.env = *trained;
    ApplyEpisodeFlags(f.episodes, &options);
    options.env.radar.start_x = f.start_x;
    options.env.radar.start_y = f.start_y;
    options.stochastic = f.stochastic;
    if (throttled) {
      options.throttle =
          eval::ThrottleOptions{*eval::ParseTrigger(f.trigger), f.throttle, *eval::ParseFallback(f.fallback)};
    }
    absl::StatusOr<eval::EvalResult> r = eval::EvaluateCheckpoint(path, options);
    if (!r.ok()) return ReportError("eval", r.status());
    results.emplace_back(path, std::move(*r));
  }
  if (f.pool && results.size() > 1) {
    std::vector<eval::EvalResult> all;
    for (const auto& [path, r] : results) all.push_back(r);
    results.emplace_back("pooled", eval::PoolResults(all));
  }
  if (f.json) {
    const auto json = [&](const eval::EvalResult& r) {
      nlohmann::json j = eval::EvalResultToJson(r, throttled);
      if (f.stochastic) j["stochastic"] = true;
      return j;
    };
    if (results.size() == 1) {
      std::cout << json(results[0].second).dump() << "\n";
    } else {
      nlohmann::json all = nlohmann::json::array();
      for (const auto& [path, r] : results) {
        nlohmann::json j = json(r);
        j["checkpoint"] = path;
        all.push_back(j);
      }
      std::cout << all.dump() << "\n";
    }
  } else {
    const std::string where =
        radar ? fmt::format("detection scale {}, start ({}, {})", f.episodes.detection_scale, f.start_x, f.start_y)
              : std::string("as trained");
    std::cout << fmt::format("{} episodes per checkpoint, {} policy, {}, seed {}{}\n\n", f.episodes.episodes,
                             f.stochastic ? "stochastic" : "deterministic", where, f.episodes.seed,
                             throttled ? fmt::format(", throttle: {} ({})", ThrottleText(f), f.fallback) : "")
              << eval::EvalResultToMarkdown(results, throttled);
  }
  return kExitOk;
}

}  // namespace

void AddEpisodeFlags(CLI::App* app, EpisodeFlags* f) {
  app->add_option("--episodes", f->episodes, "Episodes per checkpoint")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}))
      ->capture_default_str();
  app->add_option("--seed", f->seed, "Seed of the evaluation episodes")->capture_default_str();
  app->add_option("--detection-scale", f->detection_scale, "sigma2 of the radar")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--threads", f->threads, "Evaluation threads (results do not depend on it)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
}

void ApplyEpisodeFlags(const EpisodeFlags& f, eval::EvalOptions* options) {
  options->episodes = f.episodes;
  options->seed = f.seed;
  options->env.radar.detection_scale = f.detection_scale;
  options->threads = f.threads;
}

Subcommand AddEvalCommand(CLI::App& parent) {
  auto f = std::make_shared<EvalFlags>();
  CLI::App* app = parent.add_subcommand(
      "eval", "Evaluate checkpoints' policies (deterministic unless --stochastic): Table 1 statistics");
  app->add_option("--checkpoint", f->checkpoints, "Checkpoint file (repeat to compare side by side)")
      ->required()
      ->check(CLI::ExistingFile);
  AddEpisodeFlags(app, &f->episodes);
  app->add_option("--start-x", f->start_x, "Start x in nmi (training uses 45)")->capture_default_str();
  app->add_option("--start-y", f->start_y, "Start y in nmi (training uses 0)")->capture_default_str();
  CLI::Option* throttle =
      app->add_option("--throttle", f->throttle,
                      "Take the --fallback action where the --throttle-trigger fires: u_e(s, pi(s)) above this "
                      "(uncertainty), with this probability a step (random), or the radar nearer than this many nmi "
                      "(distance)")
          ->check(CLI::NonNegativeNumber);
  app->add_option("--throttle-trigger", f->trigger, "uncertainty, random (a matched-rate control) or distance")
      ->check(CLI::IsMember(eval::TriggerNames()))
      ->needs(throttle)
      ->capture_default_str();
  app->add_option("--fallback", f->fallback,
                  "What a throttled step does: hold (the heading), turn-away (from the radar, at full rate: an oracle "
                  "that knows where the radar is) or least-uncertain (of nine actions, the one of lowest u_e: only "
                  "what the agent observes)")
      ->check(CLI::IsMember(eval::FallbackNames()))
      ->needs(throttle)
      ->capture_default_str();
  app->add_flag("--pool", f->pool, "Add a column over the episodes of all checkpoints (e.g. seeds)");
  app->add_flag("--json", f->json,
                "Print JSON instead of a Markdown table: one object for one checkpoint, an array of objects with "
                "a \"checkpoint\" key (\"pooled\" for --pool) for several");
  app->add_flag("--stochastic", f->stochastic,
                "Sample actions from the tanh-Gaussian policy, as the actors do in training, instead of tanh(mu)");
  return {app, [f, app] { return Run(*f, *app); }};
}

}  // namespace desac::cli
