// A learning-curve study's analysis (docs/results/PLAN.md, Plan 2): every
// run's kept checkpoints as `scripts/curves.sh collect` writes them
// (docs/results/curves/SETTING.json), reduced to one value per seed (a
// measure's mean over the checkpoints of a window of updates) and compared
// between arms at the seed level: exact permutation tests, Holm's adjustment,
// and the minimum detectable difference of the study's own spread.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stats.h"
#include "nlohmann/json.hpp"

namespace desac::eval {

struct CurveCheckpoint {
  int64_t update = 0;
  // policy ("deterministic", "stochastic") -> measure ("detection_probability", ...) -> value
  std::map<std::string, std::map<std::string, double>> values;
};

struct CurveRun {
  std::string arm;
  int64_t seed = 0;
  std::vector<CurveCheckpoint> checkpoints;  // ascending updates
};

// The runs of a collected file; `source` names it in errors (which say the
// run and the key). Checkpoints come out in ascending order of update.
absl::StatusOr<std::vector<CurveRun>> ParseCurves(const nlohmann::json& file, const std::string& source);
absl::StatusOr<std::vector<CurveRun>> ReadCurves(const std::string& path);

struct EndpointOptions {
  int64_t from = 25'000, to = 50'000;  // the window of updates, both ends included
  std::string policy = "deterministic";
  std::string measure = "detection_probability";
  std::string against = "desac";  // every other arm is compared with this one
  double alpha = 0.05;            // family-wise, Holm over the comparisons
  double power = 0.8;             // of the minimum detectable differences
};

struct ArmValues {
  std::string arm;
  std::vector<int64_t> seeds;   // ascending
  std::vector<double> values;   // per seed: the measure's mean over the window's checkpoints
  double mean = 0.0, sd = 0.0;  // over seeds; sd divides by n - 1
};

struct SeedComparison {
  std::string arm;                      // the difference is `against` minus this arm
  common::PermutationTest permutation;  // exact up to kMaxExactSplits splits
  double holm_p = 1.0;
  // At Holm's first-step level (alpha over the comparisons) and at alpha.
  double mdd_first_step = 0.0, mdd_alpha = 0.0;
  std::string verdict;
};

struct EndpointReport {
  EndpointOptions options;
  std::vector<int64_t> window_updates;  // the checkpoints every run has in the window
  std::vector<ArmValues> arms;          // `against` first, then the others by name
  std::vector<SeedComparison> comparisons;
};

// Seed-level comparisons of arms[0] against each other arm from their per-seed
// values (two seeds or more each): arms[0] minus the other, the exact
// permutation test, Holm over the comparisons, and the minimum detectable
// differences at Holm's first-step level and at alpha, at `power`.
ArmValues MakeArmValues(const std::string& arm, std::vector<int64_t> seeds, std::vector<double> values);
std::vector<SeedComparison> CompareSeeds(const std::vector<ArmValues>& arms, double alpha, double power);
std::string ComparisonsMarkdown(const std::vector<ArmValues>& arms, const std::vector<SeedComparison>& comparisons,
                                double alpha, double power);
nlohmann::json ComparisonsJson(const std::vector<ArmValues>& arms, const std::vector<SeedComparison>& comparisons);

// Every split is counted up to this many (10 against 10 seeds: 184,756).
inline constexpr int64_t kMaxExactSplits = 2'000'000;

// InvalidArgument naming the run when a run lacks a checkpoint of the
// window that another has, a value of the policy and measure, or when an arm
// has fewer than two seeds; NotFound when `against` is no arm.
absl::StatusOr<EndpointReport> Endpoint(const std::vector<CurveRun>& runs, const EndpointOptions& options);

std::string EndpointMarkdown(const EndpointReport& report);
nlohmann::json EndpointJson(const EndpointReport& report);

// Per arm and update, the measure's mean over the arm's seeds: a figure's data.
struct CurveMeans {
  std::vector<std::string> arms;
  std::vector<int64_t> updates;
  std::vector<std::vector<double>> means;  // [arm][update]
};
absl::StatusOr<CurveMeans> MeanCurves(const std::vector<CurveRun>& runs, const std::string& policy,
                                      const std::string& measure);

}  // namespace desac::eval
