// `desac compare`: methods ("arms"), one checkpoint per seed each, on the same
// evaluation episodes; per-seed values, pooled Wilson intervals, and for each
// pair of arms the seed-level difference with an exact permutation test
// (Holm-adjusted over the pairs of the call), Welch's and the bootstrap's
// intervals, the interquartile means and the probability of improvement.
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "cli/command.h"
#include "cli/episode_flags.h"
#include "common/stats.h"
#include "eval/evaluation.h"
#include "fmt/format.h"
#include "fmt/ranges.h"
#include "job/run_files.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct CompareFlags {
  std::vector<std::vector<std::string>> arms;  // each: label, checkpoints...
  std::string against;
  EpisodeFlags episodes;
  int resamples = 10'000;
  double alpha = 0.05;
  bool stochastic = false;
  bool json = false;
};

// A per-seed measure: what it is called, how it is printed, and which way is better.
struct Measure {
  const char* key;
  const char* name;
  int digits;
  bool lower_is_better;
  bool radar_only;
  double (*of)(const eval::EvalResult&);
};

const Measure kMeasures[] = {
    {"detection", "detection", 3, true, true, [](const eval::EvalResult& r) { return r.stats.detection_rate(); }},
    {"mean_return", "mean return", 2, false, false, [](const eval::EvalResult& r) { return r.stats.returns.mean; }},
    {"closest_approach_mean", "mean closest approach (nmi)", 2, false, true,
     [](const eval::EvalResult& r) { return r.stats.closest.mean; }},
};
constexpr size_t kMeasureCount = std::size(kMeasures);
constexpr double kPower = 0.8;  // of the detectable differences

// The measures an environment has: all for the radar, the return otherwise.
std::vector<size_t> MeasuresOf(const env::EnvOptions& environment) {
  std::vector<size_t> used;
  for (size_t m = 0; m < kMeasureCount; ++m) {
    if (env::IsRadar(environment) || !kMeasures[m].radar_only) used.push_back(m);
  }
  return used;
}

struct Arm {
  std::string label;
  std::vector<std::string> paths;
  std::vector<eval::EvalResult> seeds;
  std::vector<double> values[kMeasureCount];  // per measure, per seed
  eval::EvalResult pooled;
};

// Evaluates every checkpoint of `arm` in the environment it was trained in;
// every checkpoint of a call must share one (*environment, set by the first).
absl::Status EvaluateArm(const eval::EvalOptions& base, std::optional<env::EnvOptions>* environment, Arm* arm) {
  for (const std::string& path : arm->paths) {
    absl::StatusOr<env::EnvOptions> trained = job::TrainedEnvOptions(path);
    if (!trained.ok()) return trained.status();
    if (!environment->has_value()) *environment = *trained;
    if (job::EnvJson(*trained) != job::EnvJson(**environment)) {
      return absl::InvalidArgumentError(
          fmt::format("'{}' was trained in {}, the first checkpoint in {}: compare arms of one environment", path,
                      job::EnvJson(*trained).dump(), job::EnvJson(**environment).dump()));
    }
    eval::EvalOptions options = base;
    options.env = *trained;
    options.env.radar.detection_scale = base.env.radar.detection_scale;
    absl::StatusOr<eval::EvalResult> r = eval::EvaluateCheckpoint(path, options);
    if (!r.ok()) return r.status();
    for (size_t m = 0; m < kMeasureCount; ++m) arm->values[m].push_back(kMeasures[m].of(*r));
    arm->seeds.push_back(std::move(*r));
  }
  arm->pooled = eval::PoolResults(arm->seeds);
  return absl::OkStatus();
}

absl::Status Usage(const std::string& message) { return absl::InvalidArgumentError(message); }

std::string Values(const std::vector<double>& v, int digits) {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) out += fmt::format("{}{:.{}f}", i ? ", " : "", v[i], digits);
  return out;
}

std::string Seeds(size_t n) { return fmt::format("{} seed{}", n, n == 1 ? "" : "s"); }

// One measure of one pair: first - second.
struct Difference {
  common::PermutationTest permutation;
  double holm_p = 1.0;
  common::BootstrapInterval bootstrap;
  std::optional<common::WelchInterval> welch;  // two seeds or more on each side
  double iqm_first = 0, iqm_second = 0;
  double p_improvement = 0.5;  // P(first's seed better than second's)
  // The difference detected with 80% power at Holm's first-step level
  // (alpha over the pairs), from both arms' spreads; two seeds or more a side.
  std::optional<double> detectable;
};

struct Pair {
  const Arm* first;
  const Arm* second;
  Difference measures[kMeasureCount];
  double bootstrap_null_coverage = 0;  // of the 95% bootstrap interval, at these seed counts
};

Difference Compare(const Measure& m, const std::vector<double>& first, const std::vector<double>& second,
                   int resamples) {
  Difference d;
  d.permutation = common::PermutationTestMeanDifference(first, second);
  d.bootstrap = common::BootstrapMeanDifference(first, second, resamples);
  if (first.size() >= 2 && second.size() >= 2) d.welch = common::WelchMeanDifference(first, second);
  d.iqm_first = common::InterquartileMean(first);
  d.iqm_second = common::InterquartileMean(second);
  d.p_improvement = m.lower_is_better ? common::ProbabilityLess(first, second) : common::ProbabilityLess(second, first);
  return d;
}

// What the Holm-adjusted permutation p says, in words. One seed on a side
// carries no spread over seeds, so no verdict.
std::string Verdict(const Pair& p, size_t m, double alpha) {
  std::vector<std::string> one_seed;
  for (const Arm* arm : {p.first, p.second}) {
    if (arm->seeds.size() < 2) one_seed.push_back(arm->label);
  }
  if (!one_seed.empty()) {
    return fmt::format("no seed-level verdict: one seed of {} (no spread over its seeds)",
                       fmt::join(one_seed, " and "));
  }
  const Difference& d = p.measures[m];
  if (d.holm_p >= alpha) return fmt::format("no difference at the seed level (Holm p >= {:g})", alpha);
  const bool higher = d.permutation.estimate > 0;
  const bool detection = std::string_view(kMeasures[m].key) == "detection";
  return fmt::format(
      "{} {} than {}", p.first->label,
      detection ? (higher ? "is detected more often" : "is detected less often") : (higher ? "is higher" : "is lower"),
      p.second->label);
}

nlohmann::json DifferenceJson(const Difference& d) {
  nlohmann::json j = {{"estimate", d.permutation.estimate},
                      {"permutation_p", d.permutation.p_value},
                      {"permutation_exact", d.permutation.exact},
                      {"permutation_splits", d.permutation.splits},
                      {"holm_p", d.holm_p},
                      {"bootstrap_ci95", {d.bootstrap.low, d.bootstrap.high}},
                      {"iqm", {d.iqm_first, d.iqm_second}},
                      {"probability_of_improvement", d.p_improvement}};
  j["welch_ci95"] = d.welch ? nlohmann::json{d.welch->low, d.welch->high} : nlohmann::json(nullptr);
  j["welch_df"] = d.welch ? nlohmann::json(d.welch->df) : nlohmann::json(nullptr);
  j["detectable_80"] = d.detectable ? nlohmann::json(*d.detectable) : nlohmann::json(nullptr);
  return j;
}

// The arms of the flags, checked: labels once each, files that exist, at
// most 31 seeds an arm (the permutation test enumerates a pair's splits as
// 64-bit masks); *against the --against arm (null: every pair).
absl::Status ArmsOf(const CompareFlags& f, std::vector<Arm>* arms, const Arm** against) {
  for (const std::vector<std::string>& a : f.arms) {
    for (const Arm& other : *arms) {
      if (other.label == a[0]) return Usage(fmt::format("--arm {} is given twice", a[0]));
    }
    arms->push_back({a[0], {a.begin() + 1, a.end()}, {}, {}, {}});
    for (const std::string& path : arms->back().paths) {
      if (!std::filesystem::is_regular_file(path))
        return Usage(fmt::format("--arm {}: '{}' is not a file", a[0], path));
    }
  }
  if (arms->size() < 2) return Usage("needs two --arm or more");
  for (const Arm& arm : *arms) {
    if (arm.paths.size() > 31) {
      return Usage(fmt::format("--arm {}: at most 31 checkpoints (seeds) an arm, got {}", arm.label, arm.paths.size()));
    }
  }
  *against = nullptr;
  if (f.against.empty()) return absl::OkStatus();
  for (const Arm& arm : *arms) {
    if (arm.label == f.against) *against = &arm;
  }
  if (*against == nullptr) return Usage(fmt::format("--against {}: no --arm has that label", f.against));
  return absl::OkStatus();
}

// Each arm against `against`, or every pair (the later arm first).
std::vector<Pair> PairsOf(const std::vector<Arm>& arms, const Arm* against) {
  std::vector<Pair> pairs;
  for (size_t i = 0; i < arms.size(); ++i) {
    for (size_t j = i + 1; j < arms.size(); ++j) {
      if (against == nullptr) {
        pairs.push_back({&arms[j], &arms[i], {}, 0});
      } else if (&arms[i] == against || &arms[j] == against) {
        pairs.push_back({against, &arms[i] == against ? &arms[j] : &arms[i], {}, 0});
      }
    }
  }
  return pairs;
}

// Every pair's tests of every measure: the differences, Holm over the pairs
// of each measure, the detectable differences.
void TestPairs(const CompareFlags& f, const std::vector<size_t>& measures, std::vector<Pair>* pairs) {
  for (Pair& p : *pairs) {
    for (size_t m : measures) {
      p.measures[m] = Compare(kMeasures[m], p.first->values[m], p.second->values[m], f.resamples);
    }
    p.bootstrap_null_coverage =
        common::SimulatedNullCoverage(common::IntervalMethod::kBootstrap, static_cast<int>(p.first->seeds.size()),
                                      static_cast<int>(p.second->seeds.size()));
  }
  for (size_t m : measures) {
    std::vector<double> raw;
    for (const Pair& p : *pairs) raw.push_back(p.measures[m].permutation.p_value);
    const std::vector<double> holm = common::HolmAdjust(raw);
    for (size_t k = 0; k < pairs->size(); ++k) {
      Difference& d = (*pairs)[k].measures[m];
      d.holm_p = holm[k];
      const std::vector<double>&first = (*pairs)[k].first->values[m], &second = (*pairs)[k].second->values[m];
      if (first.size() < 2 || second.size() < 2) continue;
      d.detectable = common::MinimumDetectableDifference(common::SampleStandardDeviation(first), first.size(),
                                                         common::SampleStandardDeviation(second), second.size(),
                                                         f.alpha / pairs->size(), kPower);
    }
  }
}

std::string JsonReport(const CompareFlags& f, const std::vector<Arm>& arms, const std::vector<Pair>& pairs,
                       const std::vector<size_t>& measures, const env::EnvOptions& environment) {
  const bool radar = env::IsRadar(environment);
  nlohmann::json arms_json = nlohmann::json::array();
  for (const Arm& arm : arms) {
    nlohmann::json j = {{"label", arm.label}, {"checkpoints", arm.paths}};
    for (size_t m : measures) {
      j[std::string(kMeasures[m].key) + "_per_seed"] = arm.values[m];
      j[std::string(kMeasures[m].key) + "_iqm"] = common::InterquartileMean(arm.values[m]);
    }
    j["pooled"] = eval::EvalResultToJson(arm.pooled);
    arms_json.push_back(j);
  }
  nlohmann::json pairs_json = nlohmann::json::array();
  for (const Pair& p : pairs) {
    nlohmann::json j = {
        {"first", p.first->label}, {"second", p.second->label}, {"bootstrap_null_coverage", p.bootstrap_null_coverage}};
    for (size_t m : measures) {
      nlohmann::json d = DifferenceJson(p.measures[m]);
      d["verdict"] = Verdict(p, m, f.alpha);
      j[kMeasures[m].key] = d;
    }
    pairs_json.push_back(j);
  }
  nlohmann::json all = {{"arms", arms_json},         {"pairs", pairs_json}, {"episodes", f.episodes.episodes},
                        {"seed", f.episodes.seed},   {"alpha", f.alpha},    {"environment", job::EnvJson(environment)},
                        {"stochastic", f.stochastic}};
  if (radar) all["detection_scale"] = f.episodes.detection_scale;
  return all.dump();
}

std::string MarkdownReport(const CompareFlags& f, const std::vector<Arm>& arms, const std::vector<Pair>& pairs,
                           const std::vector<size_t>& measures, const env::EnvOptions& environment) {
  const bool radar = env::IsRadar(environment);
  std::string out = fmt::format("{} episodes per checkpoint, {} policy, {}evaluation seed {}; environment {}\n\n",
                                f.episodes.episodes, f.stochastic ? "stochastic" : "deterministic",
                                radar ? fmt::format("detection scale {}, ", f.episodes.detection_scale) : std::string(),
                                f.episodes.seed, job::EnvJson(environment).dump());
  out += "| |";
  std::string rule = "| --- |";
  for (const Arm& arm : arms) {
    out += fmt::format(" {} ({}) |", arm.label, Seeds(arm.seeds.size()));
    rule += " --- |";
  }
  out += "\n" + rule + "\n";
  auto row = [&](const std::string& name, auto cell) {
    out += fmt::format("| {} |", name);
    for (const Arm& arm : arms) out += fmt::format(" {} |", cell(arm));
    out += "\n";
  };
  for (size_t m : measures) {
    const Measure& ms = kMeasures[m];
    row(fmt::format("{} per seed", ms.name), [&](const Arm& a) { return Values(a.values[m], ms.digits); });
    row(fmt::format("{}, mean over seeds [95% t interval]", ms.name), [&](const Arm& a) {
      const common::SampleSummary v = common::Summarize(a.values[m]);
      if (v.count < 2) return fmt::format("{:.{}f}", v.mean, ms.digits);
      // Summarize's variance divides by n: the standard error is sqrt(variance / (n - 1)).
      const double half = common::StudentTQuantile(0.975, v.count - 1) * std::sqrt(v.variance / (v.count - 1));
      return fmt::format("{:.{}f} [{:.{}f}, {:.{}f}]", v.mean, ms.digits, v.mean - half, ms.digits, v.mean + half,
                         ms.digits);
    });
    row(fmt::format("{}, IQM over seeds", ms.name),
        [&](const Arm& a) { return fmt::format("{:.{}f}", common::InterquartileMean(a.values[m]), ms.digits); });
    if (std::string_view(ms.key) == "detection") {
      row("detection pooled [95% Wilson]", [](const Arm& a) {
        return fmt::format("{:.3f} [{:.3f}, {:.3f}] ({} of {})", a.pooled.stats.detection_rate(),
                           a.pooled.detection_ci95.first, a.pooled.detection_ci95.second, a.pooled.stats.detected,
                           a.pooled.stats.episodes);
      });
    }
  }
  if (radar) {
    row("closest approach below 6 / 6.5 / 7 nmi, pooled", [](const Arm& a) {
      const env::ClosestApproach& c = a.pooled.stats.closest;
      return fmt::format("{:.3f} / {:.3f} / {:.3f}", c.below[0], c.below[1], c.below[2]);
    });
  }
  out += fmt::format(
      "\nSeed-level differences (first minus second) of the mean per-seed value: the exact permutation test "
      "(two-sided; every split up to 10,000, else 100,000 random ones), Holm-adjusted over the {} pair{} of this "
      "call at alpha {:g}; Welch's 95% interval; the 95% percentile bootstrap over seeds ({} resamples) with how often "
      "it contains 0 in simulated null cases at the same seed counts (normal data; nominal 0.95); P(better) is the "
      "probability that a seed of the first arm does better than one of the second (ties count half); detectable is "
      "the difference this design finds with 80% power at Holm's first-step level {:g} (normal approximation, both "
      "arms' spreads over seeds).\n",
      pairs.size(), pairs.size() == 1 ? "" : "s", f.alpha, f.resamples, f.alpha / pairs.size());
  for (size_t m : measures) {
    const Measure& ms = kMeasures[m];
    out += fmt::format(
        "\n{}:\n\n| first - second | difference | permutation p | Holm p | Welch 95% | bootstrap 95% (null coverage) "
        "| P(better) | detectable | verdict |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        ms.name);
    for (const Pair& p : pairs) {
      const Difference& d = p.measures[m];
      const std::string welch =
          d.welch ? fmt::format("[{:+.{}f}, {:+.{}f}]", d.welch->low, ms.digits, d.welch->high, ms.digits) : "-";
      out += fmt::format(
          "| {} - {} | {:+.{}f} | {:.4f}{} | {:.4f} | {} | [{:+.{}f}, {:+.{}f}] ({:.2f}) | {:.2f} | {} | {} |\n",
          p.first->label, p.second->label, d.permutation.estimate, ms.digits, d.permutation.p_value,
          d.permutation.exact ? "" : " (random splits)", d.holm_p, welch, d.bootstrap.low, ms.digits, d.bootstrap.high,
          ms.digits, p.bootstrap_null_coverage, d.p_improvement,
          d.detectable ? fmt::format("{:.{}f}", *d.detectable, ms.digits) : "-", Verdict(p, m, f.alpha));
    }
  }
  return out;
}

int Run(const CompareFlags& f) {
  std::vector<Arm> arms;
  const Arm* against = nullptr;
  if (auto s = ArmsOf(f, &arms, &against); !s.ok()) return ReportError("compare", s);
  eval::EvalOptions options;
  ApplyEpisodeFlags(f.episodes, &options);
  options.uncertainty = false;
  options.stochastic = f.stochastic;
  std::optional<env::EnvOptions> environment;
  for (Arm& arm : arms) {
    if (auto s = EvaluateArm(options, &environment, &arm); !s.ok()) return ReportError("compare", s);
  }
  std::vector<Pair> pairs = PairsOf(arms, against);
  const std::vector<size_t> measures = MeasuresOf(*environment);
  TestPairs(f, measures, &pairs);
  std::cout << (f.json ? JsonReport(f, arms, pairs, measures, *environment) + "\n"
                       : MarkdownReport(f, arms, pairs, measures, *environment));
  return kExitOk;
}

}  // namespace

Subcommand AddCompareCommand(CLI::App& parent) {
  auto f = std::make_shared<CompareFlags>();
  CLI::App* app = parent.add_subcommand(
      "compare",
      "Methods over seeds: per-seed detection, return and closest approach, pooled, and seed-level tests per pair");
  app->add_option("--arm", f->arms, "LABEL CHECKPOINT... : one method, one checkpoint per seed (repeat, two or more)")
      ->expected(2, CLI::detail::expected_max_vector_size)
      ->required();
  app->add_option("--against", f->against,
                  "Compare every other arm with the arm of this label only (default: every pair)");
  AddEpisodeFlags(app, &f->episodes);
  app->add_option("--resamples", f->resamples, "Bootstrap resamples")
      ->check(CLI::Range(100, 10'000'000))
      ->capture_default_str();
  app->add_option("--alpha", f->alpha, "Family-wise level of the Holm-adjusted verdicts")
      ->check(CLI::Range(1e-6, 0.5))
      ->capture_default_str();
  app->add_flag("--stochastic", f->stochastic, "Fly the sampled policy the actors train with, not tanh(mu)");
  app->add_flag("--json", f->json, "Print JSON instead of Markdown");
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
