#include "eval/learning_curves.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include "fmt/format.h"

namespace desac::eval {
namespace {

std::string RunName(const CurveRun& run) { return fmt::format("{} seed {}", run.arm, run.seed); }

absl::Status Malformed(const std::string& source, const std::string& where, const std::string& what) {
  return absl::InvalidArgumentError(fmt::format("{}: {}: {}", source, where, what));
}

// The value of `policy`/`measure` at a checkpoint, or an error naming the run and update.
absl::StatusOr<double> ValueAt(const CurveRun& run, const CurveCheckpoint& c, const std::string& policy,
                               const std::string& measure) {
  const auto p = c.values.find(policy);
  if (p == c.values.end() || p->second.count(measure) == 0) {
    return absl::InvalidArgumentError(
        fmt::format("{} has no {} {} at update {}", RunName(run), policy, measure, c.update));
  }
  return p->second.at(measure);
}

std::string Verdict(const SeedComparison& c, const ArmValues& first, const ArmValues& other, double alpha,
                    double power) {
  if (c.holm_p < alpha) {
    return fmt::format("{} {} than {} (Holm p < {:g})", first.arm, c.permutation.estimate > 0 ? "higher" : "lower",
                       c.arm, alpha);
  }
  return fmt::format("inconclusive at {} against {} seeds (detectable at {:.0f}% power: {:.3g})", first.seeds.size(),
                     other.seeds.size(), 100 * power, c.mdd_first_step);
}

}  // namespace

absl::StatusOr<std::vector<CurveRun>> ParseCurves(const nlohmann::json& file, const std::string& source) {
  if (!file.is_array()) return Malformed(source, "top level", "not a list of runs");
  std::vector<CurveRun> runs;
  std::set<std::pair<std::string, int64_t>> seen;
  for (size_t i = 0; i < file.size(); ++i) {
    const nlohmann::json& r = file[i];
    const std::string where = fmt::format("run {}", i);
    if (!r.is_object() || !r.contains("arm") || !r["arm"].is_string() || !r.contains("seed") ||
        !r["seed"].is_number_integer() || !r.contains("checkpoints") || !r["checkpoints"].is_array()) {
      return Malformed(source, where, "needs a string \"arm\", a whole \"seed\" and a list \"checkpoints\"");
    }
    CurveRun run{r["arm"].get<std::string>(), r["seed"].get<int64_t>(), {}};
    if (!seen.insert({run.arm, run.seed}).second) return Malformed(source, RunName(run), "listed twice");
    for (const nlohmann::json& c : r["checkpoints"]) {
      if (!c.is_object() || !c.contains("update") || !c["update"].is_number_integer()) {
        return Malformed(source, RunName(run), "a checkpoint without a whole \"update\"");
      }
      CurveCheckpoint point{c["update"].get<int64_t>(), {}};
      for (const auto& [policy, measures] : c.items()) {
        if (policy == "update") continue;
        if (!measures.is_object()) {
          return Malformed(source, fmt::format("{} update {}", RunName(run), point.update),
                           fmt::format("\"{}\" is not an object of measures", policy));
        }
        for (const auto& [measure, value] : measures.items()) {
          if (!value.is_number()) {
            return Malformed(source, fmt::format("{} update {}", RunName(run), point.update),
                             fmt::format("{} {} is not a number", policy, measure));
          }
          point.values[policy][measure] = value.get<double>();
        }
      }
      run.checkpoints.push_back(std::move(point));
    }
    std::sort(run.checkpoints.begin(), run.checkpoints.end(),
              [](const CurveCheckpoint& a, const CurveCheckpoint& b) { return a.update < b.update; });
    for (size_t k = 1; k < run.checkpoints.size(); ++k) {
      if (run.checkpoints[k].update == run.checkpoints[k - 1].update) {
        return Malformed(source, RunName(run), fmt::format("update {} listed twice", run.checkpoints[k].update));
      }
    }
    runs.push_back(std::move(run));
  }
  return runs;
}

absl::StatusOr<std::vector<CurveRun>> ReadCurves(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("cannot read '{}'", path));
  const nlohmann::json file = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (file.is_discarded()) return absl::InvalidArgumentError(fmt::format("'{}' is not JSON", path));
  return ParseCurves(file, path);
}

absl::StatusOr<EndpointReport> Endpoint(const std::vector<CurveRun>& runs, const EndpointOptions& options) {
  if (options.from > options.to) {
    return absl::InvalidArgumentError(fmt::format("the window {}-{} is empty", options.from, options.to));
  }
  if (std::none_of(runs.begin(), runs.end(), [&](const CurveRun& r) { return r.arm == options.against; })) {
    return absl::NotFoundError(fmt::format("no arm '{}' to compare with", options.against));
  }
  EndpointReport report;
  report.options = options;
  std::map<std::string, ArmValues> arms;
  for (const CurveRun& run : runs) {
    std::vector<int64_t> window;
    double sum = 0.0;
    for (const CurveCheckpoint& c : run.checkpoints) {
      if (c.update < options.from || c.update > options.to) continue;
      absl::StatusOr<double> v = ValueAt(run, c, options.policy, options.measure);
      if (!v.ok()) return v.status();
      sum += *v;
      window.push_back(c.update);
    }
    if (window.empty()) {
      return absl::InvalidArgumentError(
          fmt::format("{} has no checkpoint in updates {}-{}", RunName(run), options.from, options.to));
    }
    if (report.window_updates.empty()) report.window_updates = window;
    if (window != report.window_updates) {
      return absl::InvalidArgumentError(fmt::format("{} has {} checkpoints in updates {}-{}, the first run {}",
                                                    RunName(run), window.size(), options.from, options.to,
                                                    report.window_updates.size()));
    }
    ArmValues& arm = arms[run.arm];
    arm.arm = run.arm;
    arm.seeds.push_back(run.seed);
    arm.values.push_back(sum / static_cast<double>(window.size()));
  }
  for (auto& [name, arm] : arms) {
    if (arm.seeds.size() < 2) {
      return absl::InvalidArgumentError(
          fmt::format("arm '{}' has {} seed: a spread needs two", name, arm.seeds.size()));
    }
    // By seed, the values alongside.
    std::vector<size_t> order(arm.seeds.size());
    for (size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return arm.seeds[a] < arm.seeds[b]; });
    std::vector<int64_t> seeds;
    std::vector<double> values;
    for (size_t k : order) {
      seeds.push_back(arm.seeds[k]);
      values.push_back(arm.values[k]);
    }
    arm = MakeArmValues(name, std::move(seeds), std::move(values));
  }
  report.arms.push_back(arms.at(options.against));
  for (const auto& [name, arm] : arms) {
    if (name != options.against) report.arms.push_back(arm);
  }
  report.comparisons = CompareSeeds(report.arms, options.alpha, options.power);
  return report;
}

ArmValues MakeArmValues(const std::string& arm, std::vector<int64_t> seeds, std::vector<double> values) {
  ArmValues a{arm, std::move(seeds), std::move(values), 0.0, 0.0};
  a.mean = common::Summarize(a.values).mean;
  a.sd = common::SampleStandardDeviation(a.values);
  return a;
}

std::vector<SeedComparison> CompareSeeds(const std::vector<ArmValues>& arms, double alpha, double power) {
  const ArmValues& first = arms[0];
  const double comparisons = static_cast<double>(arms.size() - 1);
  std::vector<SeedComparison> out;
  std::vector<double> raw;
  for (size_t k = 1; k < arms.size(); ++k) {
    const ArmValues& other = arms[k];
    SeedComparison c;
    c.arm = other.arm;
    c.permutation = common::PermutationTestMeanDifference(first.values, other.values, kMaxExactSplits);
    const int64_t n_a = static_cast<int64_t>(first.values.size()), n_b = static_cast<int64_t>(other.values.size());
    c.mdd_first_step = common::MinimumDetectableDifference(first.sd, n_a, other.sd, n_b, alpha / comparisons, power);
    c.mdd_alpha = common::MinimumDetectableDifference(first.sd, n_a, other.sd, n_b, alpha, power);
    raw.push_back(c.permutation.p_value);
    out.push_back(c);
  }
  const std::vector<double> holm = common::HolmAdjust(raw);
  for (size_t k = 0; k < out.size(); ++k) {
    out[k].holm_p = holm[k];
    out[k].verdict = Verdict(out[k], first, arms[k + 1], alpha, power);
  }
  return out;
}

std::string ComparisonsMarkdown(const std::vector<ArmValues>& arms, const std::vector<SeedComparison>& comparisons,
                                double alpha, double power) {
  const size_t m = comparisons.size();
  std::string out = fmt::format(
      "Differences of the mean over seeds, {} minus each other arm: the exact two-sided permutation test (every "
      "split of the pooled seeds), Holm-adjusted over the {} comparison{} at alpha {:g}; the minimum detectable "
      "difference at {:.0f}% power (normal approximation, these arms' spreads) at Holm's first-step level {:g} and "
      "at {:g}.\n\n| difference | estimate | permutation p (splits) | Holm p | detectable at {:g} | at {:g} | verdict "
      "|\n| --- | --- | --- | --- | --- | --- | --- |\n",
      arms[0].arm, m, m == 1 ? "" : "s", alpha, 100 * power, alpha / static_cast<double>(m), alpha,
      alpha / static_cast<double>(m), alpha);
  for (const SeedComparison& c : comparisons) {
    out += fmt::format("| {} - {} | {:+.4f} | {:.4g} ({}{}) | {:.4g} | {:.4f} | {:.4f} | {} |\n", arms[0].arm, c.arm,
                       c.permutation.estimate, c.permutation.p_value, c.permutation.splits,
                       c.permutation.exact ? "" : " random", c.holm_p, c.mdd_first_step, c.mdd_alpha, c.verdict);
  }
  return out;
}

nlohmann::json ComparisonsJson(const std::vector<ArmValues>& arms, const std::vector<SeedComparison>& comparisons) {
  nlohmann::json arms_json = nlohmann::json::array(), comparisons_json = nlohmann::json::array();
  for (const ArmValues& a : arms) {
    arms_json.push_back({{"arm", a.arm}, {"seeds", a.seeds}, {"values", a.values}, {"mean", a.mean}, {"sd", a.sd}});
  }
  for (const SeedComparison& c : comparisons) {
    comparisons_json.push_back({{"difference", arms[0].arm + " - " + c.arm},
                                {"estimate", c.permutation.estimate},
                                {"permutation_p", c.permutation.p_value},
                                {"splits", c.permutation.splits},
                                {"exact", c.permutation.exact},
                                {"holm_p", c.holm_p},
                                {"detectable_first_step", c.mdd_first_step},
                                {"detectable_alpha", c.mdd_alpha},
                                {"verdict", c.verdict}});
  }
  return {{"arms", arms_json}, {"comparisons", comparisons_json}};
}

std::string EndpointMarkdown(const EndpointReport& r) {
  const EndpointOptions& o = r.options;
  std::string out = fmt::format(
      "A seed's value: the mean {} {} over its {} checkpoints of updates {}-{}.\n\n"
      "| arm | seeds | mean | sd | min | max |\n| --- | --- | --- | --- | --- | --- |\n",
      o.policy, o.measure, r.window_updates.size(), r.window_updates.front(), r.window_updates.back());
  std::set<int64_t> seeds;
  for (const ArmValues& a : r.arms) {
    const auto [lo, hi] = std::minmax_element(a.values.begin(), a.values.end());
    out +=
        fmt::format("| {} | {} | {:.4f} | {:.4f} | {:.4f} | {:.4f} |\n", a.arm, a.seeds.size(), a.mean, a.sd, *lo, *hi);
    seeds.insert(a.seeds.begin(), a.seeds.end());
  }
  out += "\nPer seed:\n\n| seed |";
  std::string rule = "| --- |";
  for (const ArmValues& a : r.arms) {
    out += fmt::format(" {} |", a.arm);
    rule += " --- |";
  }
  out += "\n" + rule + "\n";
  for (int64_t seed : seeds) {
    out += fmt::format("| {} |", seed);
    for (const ArmValues& a : r.arms) {
      const auto at = std::find(a.seeds.begin(), a.seeds.end(), seed);
      out += at == a.seeds.end() ? " |" : fmt::format(" {:.4f} |", a.values[at - a.seeds.begin()]);
    }
    out += "\n";
  }
  return out + "\n" + ComparisonsMarkdown(r.arms, r.comparisons, o.alpha, o.power);
}

nlohmann::json EndpointJson(const EndpointReport& r) {
  const EndpointOptions& o = r.options;
  nlohmann::json j = ComparisonsJson(r.arms, r.comparisons);
  j.update({{"policy", o.policy},
            {"measure", o.measure},
            {"from", o.from},
            {"to", o.to},
            {"window_updates", r.window_updates},
            {"alpha", o.alpha},
            {"power", o.power}});
  return j;
}

absl::StatusOr<CurveMeans> MeanCurves(const std::vector<CurveRun>& runs, const std::string& policy,
                                      const std::string& measure) {
  std::map<std::string, std::map<int64_t, std::vector<double>>> by_arm;
  std::set<int64_t> updates;
  for (const CurveRun& run : runs) {
    for (const CurveCheckpoint& c : run.checkpoints) {
      absl::StatusOr<double> v = ValueAt(run, c, policy, measure);
      if (!v.ok()) return v.status();
      by_arm[run.arm][c.update].push_back(*v);
      updates.insert(c.update);
    }
  }
  CurveMeans means;
  means.updates.assign(updates.begin(), updates.end());
  for (const auto& [arm, at] : by_arm) {
    means.arms.push_back(arm);
    std::vector<double> row;
    for (int64_t u : means.updates) {
      const auto it = at.find(u);
      row.push_back(it == at.end() ? std::nan("") : common::Summarize(it->second).mean);
    }
    means.means.push_back(std::move(row));
  }
  return means;
}

}  // namespace desac::eval
