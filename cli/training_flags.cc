#include "cli/training_flags.h"

#include <filesystem>
#include <fstream>
#include <iostream>

#include "env/env_file.h"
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

// Every entry of the train and learner tables: the flags come from both.
template <typename F>
void ForEachTrainingOption(job::TrainOptions& o, F&& f) {
  job::ForEachTrainOption(o, f);
  learner::ForEachLearnerOption(o.learner, f);
}

}  // namespace

void AddTrainingFlags(CLI::App* app, TrainingFlags* f, bool embedded) {
  app->add_option("--preset", f->preset,
                  "Option preset: the radar's fast (minutes, the default), fast-paper-lr (fast with Table 2's "
                  "learning rates and tau) or paper (Table 2); Pendulum-v1's pendulum (the default with --env "
                  "pendulum)")
      ->check(CLI::IsMember(job::PresetNames()));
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
  for (const char* flag : {"--preset", "--out"}) app->get_option(flag)->excludes("--resume");
  AddOptionFlags(
      app,
      [](auto&& visit) {
        job::TrainOptions o;
        ForEachTrainingOption(o, visit);
      },
      [embedded](const common::OptionInfo& info) { return embedded || !job::IsEmbeddedOnly(info); }, &f->options);
  // On desac train too, whose options refuse it in one line (its actors are threads).
  app->add_option("--env-spec", f->env_spec,
                  "JSON spec of an environment the service has no C++ for, stepped by Python actors "
                  "(desac learner; docs/ENVIRONMENTS.md)")
      ->check(CLI::ExistingFile)
      ->excludes("--env")
      ->excludes("--resume");
}

void PrintConfig(const job::TrainOptions& options) { std::cout << nlohmann::json(options).dump(2) << std::endl; }

TrainingFlags ResolveResume(const TrainingFlags& flags) {
  TrainingFlags f = flags;
  if (f.resume_if_exists && std::filesystem::exists(f.out + "/checkpoint.pt")) f.resume = f.out;
  return f;
}

absl::StatusOr<job::TrainOptions> BuildTrainOptions(const TrainingFlags& f) {
  env::EnvOptions chosen;
  if (!f.env_spec.empty()) {
    absl::StatusOr<env::EnvOptions> spec = env::ReadEnvSpecFile(f.env_spec);
    if (!spec.ok())
      return absl::InvalidArgumentError(fmt::format("--env-spec: {}", std::string(spec.status().message())));
    chosen = std::move(*spec);
  } else if (const auto env = f.options.find("--env"); env != f.options.end()) {
    chosen.name = env->second;
  }
  absl::StatusOr<job::TrainOptions> options = job::PresetOptionsFor(f.preset, chosen);
  if (!options.ok()) return options.status();
  const std::string preset = options->preset;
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
  if (auto s = ApplyOptionFlags([&](auto&& visit) { ForEachTrainingOption(*options, visit); }, f.options); !s.ok()) {
    return s;
  }
  // A --config may name another environment than the preset's.
  if (auto checked = job::PresetOptionsFor(preset, options->env); !checked.ok()) return checked.status();
  return options;
}

absl::StatusOr<job::TrainOptions> RunOptions(const TrainingFlags& f,
                                             const std::function<void(job::TrainOptions*)>& customize) {
  job::TrainOptions options;
  if (!f.resume.empty()) {
    // Only the flags that go with --resume (the machine's thread count).
    if (auto s = ApplyOptionFlags([&](auto&& visit) { ForEachTrainingOption(options, visit); }, f.options); !s.ok()) {
      return s;
    }
    return options;
  }
  absl::StatusOr<job::TrainOptions> built = BuildTrainOptions(f);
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
  return fmt::format("{} on {}, preset {}, {} updates, {}, curriculum {}, seed {}", model::AlgoName(l.network.algo),
                     o.env.name, o.preset, o.updates, critics, o.curriculum, l.seed);
}

std::string ProgressLine(const job::TrainProgress& p) {
  // Before the first episode ends there is no mean to show, and 0.00 would
  // read as a measured return and a measured detection rate.
  const bool any = p.episodes > 0;
  const std::string recent_return = any ? fmt::format("{:6.2f}", p.recent_return) : "     -";
  // Detection scale 0: an environment without a radar (curriculum none).
  const bool radar = p.detection_scale > 0;
  const std::string recent_detection =
      radar ? fmt::format("  detect {}", any ? fmt::format("{:.2f}", p.recent_detection_rate) : "   -") : "";
  return fmt::format(
      "{:>8}/{} updates {:5.1f}%  env {:>9}  {:6.1f} upd/s  {:7.0f} env/s  ETA {:>7}"
      "  return {}{}  alpha {:.4f}  u_e {:.3g}  u_a {:.3g}"
      "  critic {:.3g}{}",
      p.updates, p.total_updates, 100.0 * p.updates / p.total_updates, p.env_steps, p.updates_per_second,
      p.env_steps_per_second, Duration(p.eta_seconds), recent_return, recent_detection, p.last.alpha,
      p.last.epistemic_mean, p.last.aleatoric_mean, p.last.critic_loss,
      radar ? fmt::format("  scale {}", p.detection_scale) : "");
}

void PrintProgress(const job::TrainProgress& p) { spdlog::info("{}", ProgressLine(p)); }

void PrintEvaluation(const job::PeriodicEval& e) {
  if (e.detection_scale == 0) {
    spdlog::info("{:>8} updates  eval {} episodes: return {:6.2f}  {:.1f} s{}", e.update, e.episodes, e.return_mean,
                 e.seconds, e.best ? "  -> best.pt" : "");
    return;
  }
  spdlog::info(
      "{:>8} updates  eval {} episodes at scale {}: detection {:.3f} (upper 95% {:.3f})"
      "  return {:6.2f}  target {:.3f}  timeout {:.3f}  {:.1f} s{}",
      e.update, e.episodes, e.detection_scale, e.detection_rate, e.detection_upper95, e.return_mean, e.target_rate,
      e.timeout_rate, e.seconds, e.best ? "  -> best.pt" : "");
}

}  // namespace desac::cli
