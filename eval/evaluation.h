// Evaluation of a trained agent: the deterministic policy tanh(mu), the
// return statistics every environment has, the radar's outcome statistics
// (ENV.md), the critics' uncertainty at the visited states and, optionally,
// uncertainty throttling (ALGORITHM.md).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "env/radar_env.h"
#include "env/registry.h"
#include "env/rollout.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::model {
class Agent;
}

namespace desac::eval {

// What a throttled step does instead of the policy's action.
enum class Fallback {
  kHold,            // action 0: hold the heading (the radar), no torque (the pendulum)
  kTurnAway,        // env::TurnAwayFromRadar: an oracle, it steers by where the radar is (radar only)
  kLeastUncertain,  // of LeastUncertainCandidates, the one of lowest u_e(s, a): only what the
                    // agent observes and its own critics
};
// "hold", "turn-away", "least-uncertain": the names of the Fallback values, in their order.
const std::vector<std::string>& FallbackNames();
absl::StatusOr<Fallback> ParseFallback(std::string_view name);

// When a step is throttled.
enum class Trigger {
  kUncertainty,  // u_e(s, pi(s)) > threshold
  kRandom,       // with probability threshold, from a seeded stream: a control at a matched rate
  kDistance,     // the radar is nearer than threshold nmi: a control that knows where the radar is (radar only)
};
// "uncertainty", "random", "distance", in their order.
const std::vector<std::string>& TriggerNames();
absl::StatusOr<Trigger> ParseTrigger(std::string_view name);

// The least-uncertain fallback's candidate actions, [M, action_size] row-major:
// the grid of nine levels -1, -0.75, ..., 1 on every axis while it has at most
// 729 points (1 to 3 actions: 9, 81, 729 candidates), else the origin and 728
// draws uniform in [-1, 1]^A from a stream of `seed` (the evaluation's).
std::vector<float> LeastUncertainCandidates(int action_size, uint64_t seed);
// Writes the candidate of lowest u_e at `observation` (the first on ties) to
// action[0, A); FailedPrecondition for an agent without quantile critics.
absl::Status LeastUncertainAction(model::Agent& agent, const std::vector<float>& candidates, const float* observation,
                                  float* action);

struct ThrottleOptions {
  Trigger trigger = Trigger::kUncertainty;
  double threshold = 0.0;  // u_e, a probability in [0, 1], or nmi, as the trigger reads it
  Fallback fallback = Fallback::kHold;
};

struct EvalOptions {
  env::EnvOptions env;  // the radar's detection_scale is the evaluation's
  int64_t episodes = 1000;
  uint64_t seed = 1;
  int threads = 1;  // episodes split in fixed blocks: results do not depend on it
  // Throttling: where the trigger fires the fallback's action is taken.
  std::optional<ThrottleOptions> throttle;
  // Whether to compute u_e and u_a at every step (DESAC); the uncertainty
  // trigger and the least-uncertain fallback compute u_e whatever this says.
  bool uncertainty = true;
  // Actions sampled from the tanh-Gaussian policy, as the actors do, instead
  // of tanh(mu); each group of episodes draws from its own seeded stream, so
  // results still do not depend on the thread count.
  bool stochastic = false;

  absl::Status Validate() const;
};

struct EvalResult {
  // The radar's: detection, target and closest approach mean something
  // (other environments' episodes only run out or end).
  bool radar = true;
  env::EpisodeStats stats;
  std::pair<double, double> detection_ci95;  // Wilson
  // Means over every visited step of u_e and u_a at (s, pi(s)); absent for SAC.
  std::optional<double> epistemic_mean, aleatoric_mean;
  double throttled_share = 0.0;  // of steps, when throttling
  int64_t steps = 0;
  std::vector<env::EpisodeRecord> episodes;  // in episode order
};

// The result of episodes flown elsewhere (by actors): their statistics and
// Wilson interval, no uncertainty, no throttling.
EvalResult ResultOfEpisodes(std::vector<env::EpisodeRecord> episodes, bool radar);

// One result over the episodes of all `results` (e.g. the seeds of a method):
// statistics and interval of the union; uncertainty and throttling weighted by
// steps (uncertainty absent unless every result has it).
EvalResult PoolResults(const std::vector<EvalResult>& results);

// Episode e starts in the environment seeded EnvSeed(seed, 0, e). NotFound /
// InvalidArgument for a bad checkpoint; FailedPrecondition when throttling
// needs u_e and the checkpoint has no quantile critics.
absl::StatusOr<EvalResult> EvaluateCheckpoint(const std::string& checkpoint_path, const EvalOptions& options);

// Episode statistics as JSON, the same keys for `desac env` and `desac eval`:
// episodes, return_{min,mean,max,variance}, timeout_rate, length_mean and,
// for another environment, terminated_rate; for the radar, detected, detection_probability with its 95% Wilson interval
// (detection_ci95), target_rate and closest_approach.
nlohmann::json EpisodeStatsToJson(const env::EpisodeStats& stats, bool radar = true);
// {"mean", "p10", "median", "p90", "share_below": {"6": ..., "6.5": ..., "7": ...}} (nmi).
nlohmann::json ClosestApproachToJson(const env::ClosestApproach& closest);
// The JSON object of `desac eval --json`: EpisodeStatsToJson's keys,
// epistemic_mean, aleatoric_mean (null without quantile critics) and, when
// throttling, throttled_share.
nlohmann::json EvalResultToJson(const EvalResult& result, bool throttled = false);
// A Markdown table with one column per labelled result.
std::string EvalResultToMarkdown(const std::vector<std::pair<std::string, EvalResult>>& results,
                                 bool throttled = false);

}  // namespace desac::eval
