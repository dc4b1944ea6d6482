// `desac compare`: two methods, one checkpoint per seed each, on the same
// evaluation episodes; per-seed values, pooled Wilson intervals, and the
// seed-level difference with a bootstrap interval, so that "B is safer than
// A" is said only where that interval excludes zero.
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/episode_flags.h"
#include "common/stats.h"
#include "eval/evaluation.h"
#include "fmt/format.h"
#include "fmt/ranges.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct CompareFlags {
  std::vector<std::string> a, b;
  std::string label_a = "A", label_b = "B";
  EpisodeFlags episodes;
  int resamples = 10'000;
  bool json = false;
};

struct Arm {
  std::string label;
  std::vector<eval::EvalResult> seeds;
  std::vector<double> detection, mean_return;  // per seed
  eval::EvalResult pooled;
};

absl::StatusOr<Arm> EvaluateArm(const std::string& label, const std::vector<std::string>& paths,
                                const eval::EvalOptions& options) {
  Arm arm;
  arm.label = label;
  for (const std::string& path : paths) {
    absl::StatusOr<eval::EvalResult> r = eval::EvaluateCheckpoint(path, options);
    if (!r.ok()) return r.status();
    arm.detection.push_back(r->stats.detection_rate());
    arm.mean_return.push_back(r->stats.returns.mean);
    arm.seeds.push_back(std::move(*r));
  }
  arm.pooled = eval::PoolResults(arm.seeds);
  return arm;
}

std::string Values(const std::vector<double>& v, int digits) {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) out += fmt::format("{}{:.{}f}", i ? ", " : "", v[i], digits);
  return out;
}

double Mean(const std::vector<double>& v) { return common::Summarize(v).mean; }

std::string Seeds(size_t n) { return fmt::format("{} seed{}", n, n == 1 ? "" : "s"); }

// What the interval of (b - a) says, in words. A bootstrap over one seed has
// no spread, so with one seed on a side the interval holds only the other
// side's variation over seeds and carries no verdict.
std::string Verdict(const common::BootstrapInterval& d, const std::string& more, const std::string& less, const Arm& a,
                    const Arm& b) {
  std::vector<std::string> one_seed;
  for (const Arm* arm : {&a, &b}) {
    if (arm->seeds.size() < 2) one_seed.push_back(arm->label);
  }
  if (!one_seed.empty()) {
    return fmt::format("no seed-level verdict: one seed of {} (the interval holds no spread over its seeds)",
                       fmt::join(one_seed, " and "));
  }
  if (d.low > 0) return fmt::format("{} {} than {}", b.label, more, a.label);
  if (d.high < 0) return fmt::format("{} {} than {}", b.label, less, a.label);
  return "no difference at the seed level (the interval contains 0)";
}

int Run(const CompareFlags& f) {
  eval::EvalOptions options;
  ApplyEpisodeFlags(f.episodes, &options);
  options.uncertainty = false;
  absl::StatusOr<Arm> a = EvaluateArm(f.label_a, f.a, options);
  if (!a.ok()) return ReportError("compare", a.status());
  absl::StatusOr<Arm> b = EvaluateArm(f.label_b, f.b, options);
  if (!b.ok()) return ReportError("compare", b.status());
  const common::BootstrapInterval detection =
      common::BootstrapMeanDifference(b->detection, a->detection, f.resamples);
  const common::BootstrapInterval returns =
      common::BootstrapMeanDifference(b->mean_return, a->mean_return, f.resamples);
  const std::string detection_verdict = Verdict(detection, "is detected more often", "is detected less often", *a, *b);
  const std::string return_verdict = Verdict(returns, "has a higher mean return", "has a lower mean return", *a, *b);
  if (f.json) {
    auto arm_json = [](const Arm& arm) {
      return nlohmann::json{{"label", arm.label},
                            {"detection_per_seed", arm.detection},
                            {"mean_return_per_seed", arm.mean_return},
                            {"pooled", eval::EvalResultToJson(arm.pooled)}};
    };
    auto interval_json = [](const common::BootstrapInterval& d) {
      return nlohmann::json{{"estimate", d.estimate}, {"ci95", {d.low, d.high}}};
    };
    std::cout << nlohmann::json{{"a", arm_json(*a)},
                                {"b", arm_json(*b)},
                                {"episodes", f.episodes.episodes},
                                {"seed", f.episodes.seed},
                                {"detection_scale", f.episodes.detection_scale},
                                {"detection_difference_b_minus_a", interval_json(detection)},
                                {"mean_return_difference_b_minus_a", interval_json(returns)},
                                {"detection_verdict", detection_verdict},
                                {"return_verdict", return_verdict}}
                     .dump()
              << "\n";
    return kExitOk;
  }
  auto pooled = [](const Arm& arm) {
    return fmt::format("{:.3f} [{:.3f}, {:.3f}] ({} of {})", arm.pooled.stats.detection_rate(),
                       arm.pooled.detection_ci95.first, arm.pooled.detection_ci95.second,
                       arm.pooled.stats.detected, arm.pooled.stats.episodes);
  };
  std::cout << fmt::format(
      "{} episodes per checkpoint, detection scale {}, evaluation seed {}; {} of {}, {} of {}\n\n"
      "| | {} | {} |\n| --- | --- | --- |\n"
      "| detection per seed | {} | {} |\n"
      "| mean over seeds | {:.3f} | {:.3f} |\n"
      "| pooled [95% Wilson] | {} | {} |\n"
      "| mean return per seed | {} | {} |\n"
      "| mean over seeds | {:.2f} | {:.2f} |\n\n"
      "{} - {}, seed level (95% bootstrap over seeds, {} resamples):\n"
      "- detection: {:+.3f} [{:+.3f}, {:+.3f}]: {}\n"
      "- mean return: {:+.2f} [{:+.2f}, {:+.2f}]: {}\n",
      f.episodes.episodes, f.episodes.detection_scale, f.episodes.seed, Seeds(a->seeds.size()), f.label_a,
      Seeds(b->seeds.size()), f.label_b, f.label_a, f.label_b, Values(a->detection, 3), Values(b->detection, 3),
      Mean(a->detection), Mean(b->detection), pooled(*a), pooled(*b), Values(a->mean_return, 2),
      Values(b->mean_return, 2), Mean(a->mean_return), Mean(b->mean_return), f.label_b, f.label_a, f.resamples,
      detection.estimate, detection.low, detection.high, detection_verdict, returns.estimate, returns.low, returns.high,
      return_verdict);
  return kExitOk;
}

}  // namespace

Subcommand AddCompareCommand(CLI::App& parent) {
  auto f = std::make_shared<CompareFlags>();
  CLI::App* app = parent.add_subcommand(
      "compare", "Two methods over seeds: per-seed detection and return, pooled, and the seed-level difference");
  app->add_option("--a", f->a, "Checkpoints of method A, one per seed")->required()->check(CLI::ExistingFile);
  app->add_option("--b", f->b, "Checkpoints of method B, one per seed")->required()->check(CLI::ExistingFile);
  app->add_option("--label-a", f->label_a, "Name of method A")->capture_default_str();
  app->add_option("--label-b", f->label_b, "Name of method B")->capture_default_str();
  AddEpisodeFlags(app, &f->episodes);
  app->add_option("--resamples", f->resamples, "Bootstrap resamples")
      ->check(CLI::Range(100, 10'000'000))
      ->capture_default_str();
  app->add_flag("--json", f->json, "Print JSON instead of Markdown");
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
