// `desac train`: the embedded training job, everything in one process.
#include <atomic>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "cli/signals.h"
#include "fmt/format.h"
#include "learner/trainer.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct TrainFlags {
  std::string algo = "desac";
  std::string preset = "fast";
  std::string config;
  std::string out;
  std::string resume;
  std::string curriculum;
  uint64_t seed = 1;
  int64_t updates = 0;
  int critics = 2;
  int threads = 0;
  int actors = 1;
  int envs = 16;
  int64_t eval_episodes = 1000;
  double beta = 0.7, epistemic_weight = 0, aleatoric_weight = 0;
};

std::string Duration(double seconds) {
  const int64_t s = static_cast<int64_t>(seconds + 0.5);
  if (s >= 3600) return fmt::format("{}h{:02}m", s / 3600, s / 60 % 60);
  return fmt::format("{}m{:02}s", s / 60, s % 60);
}

void PrintProgress(const learner::TrainProgress& p) {
  std::cout << fmt::format(
                   "{:>8}/{} updates {:5.1f}%  env {:>9}  {:6.1f} upd/s  {:7.0f} env/s  ETA {:>7}"
                   "  return {:6.2f}  detect {:.2f}  alpha {:.4f}  u_e {:.3g}  u_a {:.3g}"
                   "  critic {:.3g}  scale {}",
                   p.updates, p.total_updates, 100.0 * p.updates / p.total_updates, p.env_steps,
                   p.updates_per_second, p.env_steps_per_second, Duration(p.eta_seconds),
                   p.recent_return, p.recent_detection_rate, p.last.alpha, p.last.epistemic_mean,
                   p.last.aleatoric_mean, p.last.critic_loss, p.detection_scale)
            << std::endl;
}

absl::StatusOr<learner::TrainOptions> BuildOptions(const TrainFlags& f, const CLI::App& app) {
  absl::StatusOr<learner::TrainOptions> options = learner::PresetOptions(f.preset);
  if (!options.ok()) return options.status();
  if (!f.config.empty()) {
    std::ifstream in(f.config);
    if (!in) return absl::InvalidArgumentError(fmt::format("--config: cannot read '{}'", f.config));
    const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) {
      return absl::InvalidArgumentError(fmt::format("--config: '{}' is not valid JSON", f.config));
    }
    if (auto s = learner::FromJson(j, &*options); !s.ok()) {
      return absl::InvalidArgumentError(fmt::format("--config '{}': {}", f.config, std::string(s.message())));
    }
  }
  learner::TrainOptions& o = *options;
  if (app.count("--algo")) o.learner.network.algo = *model::ParseAlgo(f.algo);
  if (app.count("--seed")) o.learner.seed = f.seed;
  if (app.count("--updates")) o.updates = f.updates;
  if (app.count("--critics")) o.learner.network.critics = f.critics;
  if (app.count("--threads")) o.learner.workers = f.threads;
  if (app.count("--actors")) o.actor_threads = f.actors;
  if (app.count("--envs")) o.envs_per_actor = f.envs;
  if (app.count("--eval-episodes")) o.eval_episodes = f.eval_episodes;
  if (app.count("--curriculum")) o.curriculum = f.curriculum;
  if (app.count("--beta")) o.learner.beta = f.beta;
  if (app.count("--epistemic-weight")) o.learner.epistemic_weight = f.epistemic_weight;
  if (app.count("--aleatoric-weight")) o.learner.aleatoric_weight = f.aleatoric_weight;
  if (auto s = o.Validate(); !s.ok()) return s;
  return options;
}

int Run(const TrainFlags& f, const CLI::App& app) {
  // First, before any thread exists, so that every thread blocks the signals.
  std::atomic<learner::Trainer*> running{nullptr};
  StopOnSignal stop_on_signal([&] {
    if (learner::Trainer* t = running.load()) t->Stop();
  });
  const bool resume = !f.resume.empty();
  learner::TrainOptions options;
  if (!resume) {
    absl::StatusOr<learner::TrainOptions> built = BuildOptions(f, app);
    if (!built.ok()) return ReportError("train", built.status());
    options = *built;
  } else if (app.count("--threads")) {
    options.learner.workers = f.threads;
  }
  const std::string out =
      resume ? f.resume
             : (f.out.empty() ? fmt::format("runs/{}-{}-seed{}", model::AlgoName(options.learner.network.algo),
                                            options.preset, options.learner.seed)
                              : f.out);
  absl::StatusOr<std::unique_ptr<learner::Trainer>> trainer = learner::Trainer::Create(options, out, resume);
  if (!trainer.ok()) return ReportError("train", trainer.status());
  const learner::TrainOptions& o = (*trainer)->options();
  std::cout << fmt::format("desac train: {} preset {}, {} updates, {} critics, curriculum {}, seed {}, "
                           "{} actor thread(s) x {} envs, writing {}{}",
                           model::AlgoName(o.learner.network.algo), o.preset, o.updates,
                           o.learner.network.critics, o.curriculum, o.learner.seed, o.actor_threads,
                           o.envs_per_actor, out, resume ? " (resumed)" : "")
            << std::endl;
  running.store(trainer->get());
  if (stop_on_signal.signal() != 0) (*trainer)->Stop();  // arrived while setting up
  const absl::Status status = (*trainer)->Run(PrintProgress);
  running.store(nullptr);
  if (!status.ok()) return ReportError("train", status);
  if (stop_on_signal.signal() != 0) {
    std::cout << fmt::format("desac train: stopped by signal {}; checkpoint in {}/checkpoint.pt, "
                             "continue with --resume {}",
                             stop_on_signal.signal(), out, out)
              << std::endl;
  } else {
    std::cout << fmt::format("desac train: done; {}/checkpoint.pt, metrics.jsonl, eval.json", out)
              << std::endl;
  }
  return kExitOk;
}

}  // namespace

Subcommand AddTrainCommand(CLI::App& parent) {
  auto f = std::make_shared<TrainFlags>();
  CLI::App* app = parent.add_subcommand(
      "train", "Train SAC or DESAC in one process: actor threads, in-process replay, the learner");
  app->add_option("--algo", f->algo, "Algorithm")->check(CLI::IsMember({"desac", "sac"}))->capture_default_str();
  app->add_option("--preset", f->preset, "Option preset: fast (about half an hour) or paper (Table 2)")
      ->check(CLI::IsMember({"fast", "paper"}))
      ->capture_default_str();
  app->add_option("--config", f->config, "JSON file of train options, applied over the preset")
      ->check(CLI::ExistingFile);
  app->add_option("--out", f->out, "Output directory (default runs/ALGO-PRESET-seedS)");
  app->add_option("--resume", f->resume, "Continue the run in this directory from its checkpoint")
      ->check(CLI::ExistingDirectory)
      ->excludes("--config");
  app->add_option("--seed", f->seed, "Seed of networks, actors and replay")->capture_default_str();
  app->add_option("--updates", f->updates, "Learner updates (default: the preset's)")
      ->check(CLI::Range(int64_t{1}, int64_t{1'000'000'000}));
  app->add_option("--critics", f->critics, "Critics in the ensemble, N")->check(CLI::Range(1, 64))->capture_default_str();
  app->add_option("--threads", f->threads, "Learner worker threads W (default min(N, cores))")->check(CLI::Range(1, 256));
  app->add_option("--actors", f->actors, "Actor threads")->check(CLI::Range(1, 256))->capture_default_str();
  app->add_option("--envs", f->envs, "Environments per actor thread")->check(CLI::Range(1, 65536))->capture_default_str();
  app->add_option("--curriculum", f->curriculum, "Detection scale by update, e.g. 1@0,4@200000,9@400000");
  app->add_option("--eval-episodes", f->eval_episodes, "Episodes of the final evaluation")
      ->check(CLI::Range(int64_t{0}, int64_t{100'000'000}))
      ->capture_default_str();
  app->add_option("--beta", f->beta, "CVaR level beta (DESAC)")->check(CLI::Range(1e-6, 1.0));
  app->add_option("--epistemic-weight", f->epistemic_weight, "Intrinsic reward weight w_e (DESAC)");
  app->add_option("--aleatoric-weight", f->aleatoric_weight, "Intrinsic reward weight w_a (DESAC)");
  for (const char* flag : {"--algo", "--preset", "--out", "--seed", "--updates", "--critics", "--actors",
                           "--envs", "--curriculum", "--eval-episodes", "--beta", "--epistemic-weight",
                           "--aleatoric-weight"}) {
    app->get_option(flag)->excludes("--resume");
  }
  return {app, [f, app] { return Run(*f, *app); }};
}

}  // namespace desac::cli
