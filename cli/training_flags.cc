#include "cli/training_flags.h"

#include <filesystem>
#include <fstream>
#include <iostream>

#include "fmt/format.h"
#include "model/iqn_head.h"
#include "nlohmann/json.hpp"
#include "spdlog/spdlog.h"

namespace desac::cli {
namespace {

std::string Duration(double seconds) {
  const int64_t s = static_cast<int64_t>(seconds + 0.5);
  if (s >= 3600) return fmt::format("{}h{:02}m", s / 3600, s / 60 % 60);
  return fmt::format("{}m{:02}s", s / 60, s % 60);
}

}  // namespace

void AddTrainingFlags(CLI::App* app, TrainingFlags* f) {
  app->add_option("--algo", f->algo, "Algorithm")->check(CLI::IsMember(model::AlgoNames()))->capture_default_str();
  app->add_option("--preset", f->preset,
                  "Option preset: fast (minutes), fast-paper-lr (fast with Table 2's learning rates and tau) "
                  "or paper (Table 2)")
      ->check(CLI::IsMember(job::PresetNames()))
      ->capture_default_str();
  app->add_option("--config", f->config, "JSON file of train options, applied over the preset")
      ->check(CLI::ExistingFile);
  app->add_option("--out", f->out, "Output directory (default runs/ALGO-PRESET-seedS)");
  app->add_option("--resume", f->resume, "Continue the run in this directory from its checkpoint")
      ->check(CLI::ExistingDirectory)
      ->excludes("--config");
  app->add_flag("--resume-if-exists", f->resume_if_exists,
                "Continue the run in --out if it holds a checkpoint, else start it (for restarted containers)")
      ->needs("--out")
      ->excludes("--resume");
  app->add_flag("--print-config", f->print_config,
                "Print the options the run would train with (preset, --config and flags resolved; a resumed run's "
                "own), as a --config file, and exit");
  app->add_option("--seed", f->seed, "Seed of networks, actors and replay")->capture_default_str();
  app->add_option("--updates", f->updates, "Learner updates (default: the preset's)")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}));
  app->add_option("--critics", f->critics, "Critics in the ensemble, N")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  app->add_option("--threads", f->threads, "Learner worker threads W (default min(N, cores))")
      ->check(CLI::Range(1, 256));
  app->add_option("--curriculum", f->curriculum, "Detection scale by update, e.g. 1@0,4@200000,9@400000");
  app->add_option("--eval-episodes", f->eval_episodes, "Episodes of the final evaluation")
      ->check(CLI::Range(int64_t{0}, int64_t{100'000'000}))
      ->capture_default_str();
  app->add_option("--eval-every", f->eval_every,
                  "Periodic evaluation every E updates, 0 = none (default: the preset's)")
      ->check(CLI::Range(int64_t{0}, int64_t{1'000'000'000}));
  app->add_option("--push-every", f->push_every, "Publish the policy to the actors every P updates")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}))
      ->capture_default_str();
  app->add_option("--beta", f->beta, "CVaR level beta (DESAC)")->check(CLI::Range(1e-6, 1.0));
  app->add_option("--epistemic-weight", f->epistemic_weight, "Intrinsic reward weight w_e (DESAC)");
  app->add_option("--aleatoric-weight", f->aleatoric_weight, "Intrinsic reward weight w_a (DESAC)");
  app->add_option("--intrinsic-at", f->intrinsic_at,
                  "Where u_e, u_a are computed (DESAC): next = (s', a') from the target critics, current = (s, a) "
                  "from the online critics, as the paper writes them")
      ->check(CLI::IsMember({"next", "current"}))
      ->capture_default_str();
  app->add_flag("--mask-intrinsic-on-terminal", f->mask_intrinsic_on_terminal,
                "No intrinsic terms on terminal transitions (DESAC)");
  AddRadarFlags(app, &f->radar);
  for (const char* flag : kRadarFlagNames) app->get_option(flag)->excludes("--resume");
  for (const char* flag : {"--algo", "--preset", "--out", "--seed", "--updates", "--critics", "--curriculum",
                           "--eval-episodes", "--eval-every", "--push-every", "--beta", "--epistemic-weight",
                           "--aleatoric-weight", "--intrinsic-at", "--mask-intrinsic-on-terminal"}) {
    app->get_option(flag)->excludes("--resume");
  }
}

void PrintConfig(const job::TrainOptions& options) { std::cout << nlohmann::json(options).dump(2) << std::endl; }

TrainingFlags ResolveResume(const TrainingFlags& flags) {
  TrainingFlags f = flags;
  if (f.resume_if_exists && std::filesystem::exists(f.out + "/checkpoint.pt")) f.resume = f.out;
  return f;
}

absl::StatusOr<job::TrainOptions> BuildTrainOptions(const TrainingFlags& f, const CLI::App& app) {
  absl::StatusOr<job::TrainOptions> options = job::PresetOptions(f.preset);
  if (!options.ok()) return options.status();
  if (!f.config.empty()) {
    std::ifstream in(f.config);
    if (!in) return absl::InvalidArgumentError(fmt::format("--config: cannot read '{}'", f.config));
    const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) {
      return absl::InvalidArgumentError(fmt::format("--config: '{}' is not valid JSON", f.config));
    }
    if (auto s = job::FromJson(j, &*options); !s.ok()) {
      return absl::InvalidArgumentError(fmt::format("--config '{}': {}", f.config, std::string(s.message())));
    }
  }
  job::TrainOptions& o = *options;
  if (app.count("--algo")) o.learner.network.algo = *model::ParseAlgo(f.algo);
  if (app.count("--seed")) o.learner.seed = f.seed;
  if (app.count("--updates")) o.updates = f.updates;
  if (app.count("--critics")) o.learner.network.critics = f.critics;
  if (app.count("--threads")) o.learner.workers = f.threads;
  if (app.count("--eval-episodes")) o.eval_episodes = f.eval_episodes;
  if (app.count("--eval-every")) o.eval_every = f.eval_every;
  if (app.count("--push-every")) o.push_every = f.push_every;
  if (app.count("--curriculum")) o.curriculum = f.curriculum;
  if (app.count("--beta")) o.learner.beta = f.beta;
  if (app.count("--epistemic-weight")) o.learner.epistemic_weight = f.epistemic_weight;
  if (app.count("--aleatoric-weight")) o.learner.aleatoric_weight = f.aleatoric_weight;
  if (app.count("--intrinsic-at")) o.learner.intrinsic_at = *learner::ParseIntrinsicAt(f.intrinsic_at);
  if (app.count("--mask-intrinsic-on-terminal")) o.learner.mask_intrinsic_on_terminal = true;
  ApplyRadarFlags(f.radar, app, &o.env);
  return options;
}

absl::StatusOr<job::TrainOptions> RunOptions(const TrainingFlags& f, const CLI::App& app,
                                             const std::function<void(job::TrainOptions*)>& customize) {
  job::TrainOptions options;
  if (!f.resume.empty()) {
    if (app.count("--threads")) options.learner.workers = f.threads;
    return options;
  }
  absl::StatusOr<job::TrainOptions> built = BuildTrainOptions(f, app);
  if (!built.ok()) return built.status();
  customize(&*built);
  if (auto s = built->Validate(); !s.ok()) return s;
  return built;
}

std::string OutputDirectory(const TrainingFlags& f, const job::TrainOptions& o) {
  if (!f.resume.empty()) return f.resume;
  if (!f.out.empty()) return f.out;
  return fmt::format("runs/{}-{}-seed{}", model::AlgoName(o.learner.network.algo), o.preset, o.learner.seed);
}

std::string RunSummary(const job::TrainOptions& o) {
  const learner::LearnerOptions& l = o.learner;
  std::string critics = fmt::format("{} critics", l.network.critics);
  if (model::Info(l.network.algo).quantile_critics) {
    critics += l.reference_critic ? " (LibTorch graph)"
                                  : fmt::format(" (fused kernels {})", model::KernelIsaName(model::BestKernelIsa()));
  }
  return fmt::format("{} preset {}, {} updates, {}, curriculum {}, seed {}", model::AlgoName(l.network.algo), o.preset,
                     o.updates, critics, o.curriculum, l.seed);
}

std::string ProgressLine(const job::TrainProgress& p) {
  // Before the first episode ends there is no mean to show, and 0.00 would
  // read as a measured return and a measured detection rate.
  const bool any = p.episodes > 0;
  const std::string recent_return = any ? fmt::format("{:6.2f}", p.recent_return) : "     -";
  const std::string recent_detection = any ? fmt::format("{:.2f}", p.recent_detection_rate) : "   -";
  return fmt::format(
      "{:>8}/{} updates {:5.1f}%  env {:>9}  {:6.1f} upd/s  {:7.0f} env/s  ETA {:>7}"
      "  return {}  detect {}  alpha {:.4f}  u_e {:.3g}  u_a {:.3g}"
      "  critic {:.3g}  scale {}",
      p.updates, p.total_updates, 100.0 * p.updates / p.total_updates, p.env_steps, p.updates_per_second,
      p.env_steps_per_second, Duration(p.eta_seconds), recent_return, recent_detection, p.last.alpha,
      p.last.epistemic_mean, p.last.aleatoric_mean, p.last.critic_loss, p.detection_scale);
}

void PrintProgress(const job::TrainProgress& p) { spdlog::info("{}", ProgressLine(p)); }

void PrintEvaluation(const job::PeriodicEval& e) {
  spdlog::info(
      "{:>8} updates  eval {} episodes at scale {}: detection {:.3f} (upper 95% {:.3f})"
      "  return {:6.2f}  target {:.3f}  timeout {:.3f}  {:.1f} s{}",
      e.update, e.episodes, e.detection_scale, e.detection_rate, e.detection_upper95, e.return_mean, e.target_rate,
      e.timeout_rate, e.seconds, e.best ? "  -> best.pt" : "");
}

}  // namespace desac::cli
