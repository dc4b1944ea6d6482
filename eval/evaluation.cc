#include "eval/evaluation.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <thread>

#include "common/random.h"
#include "common/stats.h"
#include "fmt/format.h"
#include "fmt/ranges.h"
#include "model/agent.h"
#include "nlohmann/json.hpp"

namespace desac::eval {
namespace {

// Episodes run in lockstep groups so the policy sees one batch per step.
constexpr int64_t kGroup = 64;
// The stream of a group's stochastic actions: DeriveSeed({seed, this, first episode}).
constexpr uint64_t kStochasticActions = 0x5ac7;
// The stream of a group's random throttling: DeriveSeed({seed, this, first episode}).
constexpr uint64_t kRandomTrigger = 0x7417;
// The least-uncertain fallback's candidates: the grid of 9 levels (-1, -0.75,
// ..., 1) on every action axis while it has at most kMaxCandidates points
// (A <= 3), else the origin and uniform draws from [-1, 1]^A, the same for
// every step of an evaluation of one seed.
constexpr int kLevels = 9;
constexpr int kMaxCandidates = 729;
// The stream of the drawn candidates: DeriveSeed({seed, this}).
constexpr uint64_t kCandidateDraws = 0xca4d;

// Whether throttling needs u_e at (s, pi(s)) or at candidate actions.
bool ThrottleNeedsUncertainty(const EvalOptions& o) {
  return o.throttle &&
         (o.throttle->trigger == Trigger::kUncertainty || o.throttle->fallback == Fallback::kLeastUncertain);
}

}  // namespace

std::vector<float> LeastUncertainCandidates(int action_size, uint64_t seed) {
  int64_t grid = 1;
  for (int d = 0; d < action_size && grid <= kMaxCandidates; ++d) grid *= kLevels;
  std::vector<float> c;
  if (grid <= kMaxCandidates) {
    c.resize(grid * action_size);
    for (int64_t m = 0; m < grid; ++m) {
      int64_t digits = m;  // m in base 9, the last axis fastest
      for (int d = action_size - 1; d >= 0; --d, digits /= kLevels) {
        c[m * action_size + d] = -1.0f + 2.0f * static_cast<float>(digits % kLevels) / (kLevels - 1);
      }
    }
    return c;
  }
  common::Random random(common::DeriveSeed({seed, kCandidateDraws}));
  c.assign(static_cast<size_t>(action_size), 0.0f);
  for (int64_t k = action_size; k < int64_t{kMaxCandidates} * action_size; ++k) c.push_back(random.Uniform(-1, 1));
  return c;
}

absl::Status LeastUncertainAction(model::Agent& agent, const std::vector<float>& candidates, const float* observation,
                                  float* action) {
  const int d = agent.options().observation_size, a = agent.options().action_size;
  const int64_t m = static_cast<int64_t>(candidates.size()) / a;
  std::vector<float> obs(m * d), ue(m), ua(m);
  for (int64_t c = 0; c < m; ++c) std::copy(observation, observation + d, &obs[c * d]);
  if (auto s = agent.Uncertainty(obs.data(), candidates.data(), m, ue.data(), ua.data()); !s.ok()) return s;
  const int64_t best = std::min_element(ue.begin(), ue.end()) - ue.begin();
  std::copy_n(&candidates[best * a], a, action);
  return absl::OkStatus();
}

namespace {

// Whether the trigger fires at a step whose u_e is `ue` (the random trigger
// draws from `random`; radar_distance is read by the distance trigger only).
bool Fires(const ThrottleOptions& t, float ue, common::Random& random, double radar_distance) {
  switch (t.trigger) {
    case Trigger::kUncertainty:
      return ue > t.threshold;
    case Trigger::kRandom:
      return random.Uniform() < t.threshold;
    case Trigger::kDistance:
      return radar_distance < t.threshold;
  }
  return false;
}

// The fallback's action (every component) at `observation`; `candidates` are
// the least-uncertain fallback's.
absl::Status FallbackAction(model::Agent& agent, const EvalOptions& o, const std::vector<float>& candidates,
                            const float* observation, float* action) {
  switch (o.throttle->fallback) {
    case Fallback::kHold:
      std::fill_n(action, agent.options().action_size, 0.0f);
      return absl::OkStatus();
    case Fallback::kTurnAway:  // the radar's: one action
      *action = env::TurnAwayFromRadar(o.env.radar, observation);
      return absl::OkStatus();
    case Fallback::kLeastUncertain:
      return LeastUncertainAction(agent, candidates, observation, action);
  }
  return absl::OkStatus();
}

// The least-uncertain fallback's candidates if it is the fallback, else none.
std::vector<float> Candidates(const model::Agent& agent, const EvalOptions& o) {
  if (!o.throttle || o.throttle->fallback != Fallback::kLeastUncertain) return {};
  return LeastUncertainCandidates(agent.options().action_size, o.seed);
}

struct BlockResult {
  double epistemic_sum = 0, aleatoric_sum = 0;
  int64_t steps = 0, throttled = 0;
};

// Calls run_group(g, n, trigger_random) for each group [g, g + n) of the
// episodes [begin, end), with the agent's stochastic stream and the random
// trigger's seeded by the group's first episode.
template <typename RunGroup>
absl::Status ForEachGroup(model::Agent& agent, const EvalOptions& o, int64_t begin, int64_t end, RunGroup&& run_group) {
  for (int64_t g = begin; g < end; g += kGroup) {
    const int64_t n = std::min(kGroup, end - g);
    if (o.stochastic) agent.Reseed(common::DeriveSeed({o.seed, kStochasticActions, static_cast<uint64_t>(g)}));
    common::Random trigger_random(common::DeriveSeed({o.seed, kRandomTrigger, static_cast<uint64_t>(g)}));
    if (auto s = run_group(g, n, trigger_random); !s.ok()) return s;
  }
  return absl::OkStatus();
}

// The radar's episodes [g, g + n), each a RadarEnv, the live ones acted on as
// one batch (the closest approach needs the radar's distance).
absl::Status RunRadarGroup(model::Agent& agent, const EvalOptions& o, bool uncertainty, int64_t g, int64_t n,
                           common::Random& trigger_random, std::vector<env::EpisodeRecord>& records, BlockResult* out) {
  const std::vector<float> candidates = Candidates(agent, o);
  std::vector<env::RadarEnv> envs;
  std::vector<float> obs(n * env::kRadarObservationSize), actions(n), ue(n), ua(n);
  std::vector<int64_t> live(n);
  for (int64_t i = 0; i < n; ++i) {
    envs.push_back(*env::RadarEnv::Create(o.env.radar, env::EnvSeed(o.seed, 0, g + i)));
    const env::Observation first = envs.back().Reset();
    std::copy(first.begin(), first.end(), &obs[i * env::kRadarObservationSize]);
    live[i] = i;
    records[g + i] = {};
    env::RecordStart(envs.back(), &records[g + i]);
  }
  while (!live.empty()) {
    const int64_t m = static_cast<int64_t>(live.size());
    agent.Act(obs.data(), m, /*deterministic=*/!o.stochastic, actions.data());
    if (uncertainty) {
      if (auto s = agent.Uncertainty(obs.data(), actions.data(), m, ue.data(), ua.data()); !s.ok()) {
        return s;
      }
      for (int64_t j = 0; j < m; ++j) {
        out->epistemic_sum += ue[j];
        out->aleatoric_sum += ua[j];
      }
    }
    std::vector<int64_t> still;
    std::vector<float> next_obs;
    for (int64_t j = 0; j < m; ++j) {
      const int64_t i = live[j];
      float a = actions[j];
      if (o.throttle && Fires(*o.throttle, ue[j], trigger_random, envs[i].radar_distance())) {
        if (auto s = FallbackAction(agent, o, candidates, &obs[j * env::kRadarObservationSize], &a); !s.ok()) return s;
        ++out->throttled;
      }
      const env::StepResult r = envs[i].Step(a);
      ++out->steps;
      env::RecordStep(envs[i], r, &records[g + i]);
      if (!r.done()) {
        still.push_back(i);
        next_obs.insert(next_obs.end(), r.observation.begin(), r.observation.end());
      }
    }
    live = std::move(still);
    obs = std::move(next_obs);
  }
  return absl::OkStatus();
}

// Episodes [g, g + n) of any environment, one BatchEnv stepped until each of
// its environments has ended its first episode (the rows that ended are
// stepped on, unrecorded).
absl::Status RunBatchGroup(model::Agent& agent, const EvalOptions& o, bool uncertainty, int64_t g, int64_t n,
                           common::Random& trigger_random, std::vector<env::EpisodeRecord>& records, BlockResult* out) {
  absl::StatusOr<std::unique_ptr<env::BatchEnv>> made =
      env::MakeBatchEnv(o.env, n, o.seed, /*actor_id=*/0, static_cast<uint64_t>(g));
  if (!made.ok()) return made.status();
  env::BatchEnv& envs = **made;
  const std::vector<float> candidates = Candidates(agent, o);
  const int obs_size = envs.spec().observation_size, act_size = envs.spec().action_size;
  std::vector<float> actions(n * act_size), ue(n), ua(n);
  std::vector<uint8_t> ended(n, 0);
  for (int64_t running = n; running > 0;) {
    const float* obs = envs.observations();
    agent.Act(obs, n, /*deterministic=*/!o.stochastic, actions.data());
    if (uncertainty) {
      if (auto s = agent.Uncertainty(obs, actions.data(), n, ue.data(), ua.data()); !s.ok()) return s;
    }
    for (int64_t i = 0; i < n; ++i) {
      if (ended[i]) continue;
      if (uncertainty) {
        out->epistemic_sum += ue[i];
        out->aleatoric_sum += ua[i];
      }
      if (o.throttle && Fires(*o.throttle, ue[i], trigger_random, /*radar_distance=*/0)) {
        if (auto s = FallbackAction(agent, o, candidates, obs + i * obs_size, &actions[i * act_size]); !s.ok()) {
          return s;
        }
        ++out->throttled;
      }
      ++out->steps;
    }
    envs.Step(actions.data());
    for (int64_t i = 0; i < n; ++i) {
      if (ended[i] || envs.outcomes()[i] == env::Outcome::kRunning) continue;
      records[g + i] = {envs.final_returns()[i], envs.final_lengths()[i], envs.outcomes()[i]};
      ended[i] = 1;
      --running;
    }
  }
  return absl::OkStatus();
}

}  // namespace

namespace {

template <typename Enum>
absl::StatusOr<Enum> ParseName(std::string_view what, std::string_view name, const std::vector<std::string>& names) {
  for (size_t i = 0; i < names.size(); ++i) {
    if (name == names[i]) return static_cast<Enum>(i);
  }
  return absl::InvalidArgumentError(fmt::format("unknown {} '{}': expected {}", what, name, fmt::join(names, ", ")));
}

}  // namespace

const std::vector<std::string>& FallbackNames() {
  static const std::vector<std::string> kNames = {"hold", "turn-away", "least-uncertain"};
  return kNames;
}

absl::StatusOr<Fallback> ParseFallback(std::string_view name) {
  return ParseName<Fallback>("fallback", name, FallbackNames());
}

const std::vector<std::string>& TriggerNames() {
  static const std::vector<std::string> kNames = {"uncertainty", "random", "distance"};
  return kNames;
}

absl::StatusOr<Trigger> ParseTrigger(std::string_view name) {
  return ParseName<Trigger>("trigger", name, TriggerNames());
}

absl::Status EvalOptions::Validate() const {
  if (auto s = env::ValidateEnvOptions(env); !s.ok()) return s;
  if (throttle && !env::IsRadar(env)) {
    if (throttle->trigger == Trigger::kDistance || throttle->fallback == Fallback::kTurnAway) {
      return absl::InvalidArgumentError(
          fmt::format("the {} needs the radar; env {} has none",
                      throttle->trigger == Trigger::kDistance ? "distance trigger" : "turn-away fallback", env.name));
    }
  }
  if (episodes < 1) return absl::InvalidArgumentError(fmt::format("episodes must be >= 1, got {}", episodes));
  if (threads < 1) return absl::InvalidArgumentError(fmt::format("threads must be >= 1, got {}", threads));
  if (throttle && !(throttle->threshold >= 0.0 && std::isfinite(throttle->threshold))) {
    return absl::InvalidArgumentError(
        fmt::format("throttle threshold must be finite and >= 0, got {}", throttle->threshold));
  }
  if (throttle && throttle->trigger == Trigger::kRandom && throttle->threshold > 1.0) {
    return absl::InvalidArgumentError(
        fmt::format("the random trigger's threshold is a probability, in [0, 1], got {}", throttle->threshold));
  }
  return absl::OkStatus();
}

EvalResult ResultOfEpisodes(std::vector<env::EpisodeRecord> episodes, bool radar) {
  EvalResult result;
  result.radar = radar;
  result.stats = env::SummarizeEpisodes(episodes);
  result.detection_ci95 = common::WilsonInterval(result.stats.detected, result.stats.episodes);
  for (const env::EpisodeRecord& e : episodes) result.steps += e.length;
  result.episodes = std::move(episodes);
  return result;
}

absl::StatusOr<EvalResult> EvaluateCheckpoint(const std::string& path, const EvalOptions& o) {
  if (auto s = o.Validate(); !s.ok()) return s;
  absl::StatusOr<std::unique_ptr<model::Agent>> probe = model::Agent::Load(path, o.seed);
  if (!probe.ok()) return probe.status();
  const EnvSpec spec = *env::SpecOf(o.env);
  if (auto s = spec.CheckSameShape(
          {fmt::format("'{}'", path), (*probe)->options().observation_size, (*probe)->options().action_size});
      !s.ok()) {
    return s;
  }
  if (ThrottleNeedsUncertainty(o) && !(*probe)->has_uncertainty()) {
    return absl::FailedPreconditionError(
        fmt::format("this throttling needs u_e, and '{}' has no quantile critics (a SAC checkpoint?)", path));
  }
  const bool uncertainty = (*probe)->has_uncertainty() && (o.uncertainty || ThrottleNeedsUncertainty(o));
  std::vector<env::EpisodeRecord> records(o.episodes);
  const int threads = static_cast<int>(std::min<int64_t>(o.threads, (o.episodes + kGroup - 1) / kGroup));
  std::vector<BlockResult> blocks(threads);
  std::vector<absl::Status> statuses(threads);
  std::vector<std::thread> workers;
  // Blocks are whole groups, so every episode meets the same batch neighbours
  // whatever the thread count.
  const int64_t groups = (o.episodes + kGroup - 1) / kGroup;
  for (int t = 0; t < threads; ++t) {
    workers.emplace_back([&, t] {
      model::SetTorchThreads(1);
      absl::StatusOr<std::unique_ptr<model::Agent>> agent =
          t == 0 ? std::move(probe) : model::Agent::Load(path, o.seed);
      if (!agent.ok()) {
        statuses[t] = agent.status();
        return;
      }
      const int64_t begin = std::min(o.episodes, groups * t / threads * kGroup);
      const int64_t end = std::min(o.episodes, groups * (t + 1) / threads * kGroup);
      statuses[t] = ForEachGroup(**agent, o, begin, end, [&](int64_t g, int64_t n, common::Random& trigger_random) {
        return env::IsRadar(o.env) ? RunRadarGroup(**agent, o, uncertainty, g, n, trigger_random, records, &blocks[t])
                                   : RunBatchGroup(**agent, o, uncertainty, g, n, trigger_random, records, &blocks[t]);
      });
    });
  }
  for (std::thread& w : workers) w.join();
  for (const absl::Status& s : statuses) {
    if (!s.ok()) return s;
  }
  EvalResult result = ResultOfEpisodes(std::move(records), env::IsRadar(o.env));
  BlockResult total;
  for (const BlockResult& b : blocks) {
    total.epistemic_sum += b.epistemic_sum;
    total.aleatoric_sum += b.aleatoric_sum;
    total.steps += b.steps;
    total.throttled += b.throttled;
  }
  if (uncertainty && total.steps > 0) {
    result.epistemic_mean = total.epistemic_sum / total.steps;
    result.aleatoric_mean = total.aleatoric_sum / total.steps;
  }
  result.throttled_share = total.steps > 0 ? static_cast<double>(total.throttled) / total.steps : 0.0;
  result.steps = total.steps;
  return result;
}

EvalResult PoolResults(const std::vector<EvalResult>& results) {
  EvalResult pooled;
  double epistemic = 0, aleatoric = 0, throttled = 0;
  bool uncertainty = !results.empty();
  for (const EvalResult& r : results) {
    pooled.radar = pooled.radar && r.radar;
    pooled.episodes.insert(pooled.episodes.end(), r.episodes.begin(), r.episodes.end());
    pooled.steps += r.steps;
    throttled += r.throttled_share * r.steps;
    uncertainty = uncertainty && r.epistemic_mean.has_value();
    if (uncertainty) {
      epistemic += *r.epistemic_mean * r.steps;
      aleatoric += *r.aleatoric_mean * r.steps;
    }
  }
  pooled.stats = env::SummarizeEpisodes(pooled.episodes);
  pooled.detection_ci95 = common::WilsonInterval(pooled.stats.detected, pooled.stats.episodes);
  if (pooled.steps > 0) {
    pooled.throttled_share = throttled / pooled.steps;
    if (uncertainty) {
      pooled.epistemic_mean = epistemic / pooled.steps;
      pooled.aleatoric_mean = aleatoric / pooled.steps;
    }
  }
  return pooled;
}

nlohmann::json ClosestApproachToJson(const env::ClosestApproach& c) {
  nlohmann::json below = nlohmann::json::object();
  for (size_t k = 0; k < std::size(env::kClosestApproachThresholds); ++k) {
    below[fmt::format("{:g}", env::kClosestApproachThresholds[k])] = c.below[k];
  }
  return {{"mean", c.mean}, {"p10", c.p10}, {"median", c.median}, {"p90", c.p90}, {"share_below", below}};
}

nlohmann::json EpisodeStatsToJson(const env::EpisodeStats& s, bool radar) {
  nlohmann::json j = {
      {"episodes", s.episodes},      {"return_min", s.returns.min},           {"return_mean", s.returns.mean},
      {"return_max", s.returns.max}, {"return_variance", s.returns.variance}, {"timeout_rate", s.timeout_rate()},
      {"length_mean", s.length_mean}};
  if (!radar) j["terminated_rate"] = s.terminated_rate();
  if (radar) {
    const std::pair<double, double> ci = common::WilsonInterval(s.detected, s.episodes);
    j["detected"] = s.detected;
    j["detection_probability"] = s.detection_rate();
    j["detection_ci95"] = {ci.first, ci.second};
    j["target_rate"] = s.target_rate();
    j["closest_approach"] = ClosestApproachToJson(s.closest);
  }
  return j;
}

nlohmann::json EvalResultToJson(const EvalResult& r, bool throttled) {
  auto optional = [](const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
  nlohmann::json j = EpisodeStatsToJson(r.stats, r.radar);
  j["epistemic_mean"] = optional(r.epistemic_mean);
  j["aleatoric_mean"] = optional(r.aleatoric_mean);
  if (throttled) j["throttled_share"] = r.throttled_share;
  return j;
}

std::string EvalResultToMarkdown(const std::vector<std::pair<std::string, EvalResult>>& results, bool throttled) {
  std::string out = "| |";
  std::string rule = "| --- |";
  for (const auto& [label, r] : results) {
    out += fmt::format(" {} |", label);
    rule += " --- |";
  }
  out += "\n" + rule + "\n";
  auto row = [&](const char* name, auto cell) {
    out += fmt::format("| {} |", name);
    for (const auto& [label, r] : results) out += fmt::format(" {} |", cell(r));
    out += "\n";
  };
  auto opt = [](const std::optional<double>& v) { return v ? fmt::format("{:.4g}", *v) : std::string("-"); };
  row("Episodes", [](const EvalResult& r) { return fmt::format("{}", r.stats.episodes); });
  row("Min return", [](const EvalResult& r) { return fmt::format("{:.4g}", r.stats.returns.min); });
  row("Mean return", [](const EvalResult& r) { return fmt::format("{:.3f}", r.stats.returns.mean); });
  row("Max return", [](const EvalResult& r) { return fmt::format("{:.3f}", r.stats.returns.max); });
  row("Variance", [](const EvalResult& r) { return fmt::format("{:.1f}", r.stats.returns.variance); });
  const bool radar = std::all_of(results.begin(), results.end(), [](const auto& r) { return r.second.radar; });
  if (radar) {
    row("Detection probability", [](const EvalResult& r) {
      return fmt::format("{:.3f} [{:.3f}, {:.3f}]", r.stats.detection_rate(), r.detection_ci95.first,
                         r.detection_ci95.second);
    });
    row("Target rate", [](const EvalResult& r) { return fmt::format("{:.3f}", r.stats.target_rate()); });
  }
  row("Timeout rate", [](const EvalResult& r) { return fmt::format("{:.3f}", r.stats.timeout_rate()); });
  if (!radar) {
    row("Terminated rate", [](const EvalResult& r) { return fmt::format("{:.3f}", r.stats.terminated_rate()); });
  }
  row("Mean length", [](const EvalResult& r) { return fmt::format("{:.1f}", r.stats.length_mean); });
  if (radar) {
    row("Closest approach, mean [p10, median, p90] (nmi)", [](const EvalResult& r) {
      const env::ClosestApproach& c = r.stats.closest;
      return fmt::format("{:.2f} [{:.2f}, {:.2f}, {:.2f}]", c.mean, c.p10, c.median, c.p90);
    });
    static_assert(std::size(env::kClosestApproachThresholds) == 3, "the row below names them");
    row("Closest approach below 6 / 6.5 / 7 nmi", [](const EvalResult& r) {
      const env::ClosestApproach& c = r.stats.closest;
      return fmt::format("{:.3f} / {:.3f} / {:.3f}", c.below[0], c.below[1], c.below[2]);
    });
  }
  row("Mean u_e", [&](const EvalResult& r) { return opt(r.epistemic_mean); });
  row("Mean u_a", [&](const EvalResult& r) { return opt(r.aleatoric_mean); });
  if (throttled) {
    row("Steps throttled", [](const EvalResult& r) { return fmt::format("{:.3f}", r.throttled_share); });
  }
  return out;
}

}  // namespace desac::eval
