#include "env/rollout.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "common/random.h"
#include "fmt/format.h"

namespace desac::env {
namespace {

// Coordinate that keeps the random policy's stream apart from the environments'.
constexpr uint64_t kPolicyStream = 0x706f6c696379ULL;

// Episode e of another environment: a BatchEnv of one.
EpisodeRecord RunBatchEpisode(const ScriptedRolloutOptions& options, int64_t e, common::Random& policy_random) {
  std::unique_ptr<BatchEnv> env = *MakeBatchEnv(options.env, 1, options.seed, 0, static_cast<uint64_t>(e));
  std::vector<float> action(env->spec().action_size, options.action);
  do {
    if (options.policy == ScriptedPolicy::kRandom) {
      for (float& a : action) a = policy_random.Uniform(-1.0f, 1.0f);
    }
    env->Step(action.data());
  } while (env->outcomes()[0] == Outcome::kRunning);
  return {env->final_returns()[0], env->final_lengths()[0], env->outcomes()[0]};
}

void RunBlock(const ScriptedRolloutOptions& options, int64_t begin, int64_t end, std::vector<EpisodeRecord>& records) {
  for (int64_t e = begin; e < end; ++e) {
    common::Random policy_random(common::DeriveSeed({options.seed, kPolicyStream, static_cast<uint64_t>(e)}));
    if (!IsRadar(options.env)) {
      records[e] = RunBatchEpisode(options, e, policy_random);
      continue;
    }
    // Options were validated by the caller, so Create cannot fail.
    RadarEnv env = *RadarEnv::Create(options.env.radar, EnvSeed(options.seed, 0, e));
    env.Reset();
    EpisodeRecord record;
    RecordStart(env, &record);
    StepResult step;
    do {
      const float action =
          options.policy == ScriptedPolicy::kConstant ? options.action : policy_random.Uniform(-1.0f, 1.0f);
      step = env.Step(action);
      RecordStep(env, step, &record);
    } while (!step.done());
    records[e] = record;
  }
}

}  // namespace

absl::Status ScriptedRolloutOptions::Validate() const {
  if (auto s = ValidateEnvOptions(env); !s.ok()) return s;
  if (!std::isfinite(action) || action < -1.0f || action > 1.0f) {
    return absl::InvalidArgumentError(fmt::format("action must be in [-1, 1], got {}", action));
  }
  if (episodes < 1) return absl::InvalidArgumentError(fmt::format("episodes must be >= 1, got {}", episodes));
  if (threads < 1) return absl::InvalidArgumentError(fmt::format("threads must be >= 1, got {}", threads));
  return absl::OkStatus();
}

absl::StatusOr<std::vector<EpisodeRecord>> RunScriptedEpisodes(const ScriptedRolloutOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  std::vector<EpisodeRecord> records(options.episodes);
  const int64_t threads = std::min<int64_t>(options.threads, options.episodes);
  std::vector<std::thread> workers;
  for (int64_t w = 0; w < threads; ++w) {
    const int64_t begin = options.episodes * w / threads;
    const int64_t end = options.episodes * (w + 1) / threads;
    workers.emplace_back(RunBlock, std::cref(options), begin, end, std::ref(records));
  }
  for (std::thread& t : workers) t.join();
  return records;
}

EpisodeStats SummarizeEpisodes(const std::vector<EpisodeRecord>& episodes) {
  EpisodeStats stats;
  stats.episodes = static_cast<int64_t>(episodes.size());
  std::vector<double> returns, closest;
  returns.reserve(episodes.size());
  closest.reserve(episodes.size());
  double length_sum = 0.0;
  for (const EpisodeRecord& e : episodes) {
    returns.push_back(e.episode_return);
    closest.push_back(e.closest_radar_distance);
    length_sum += e.length;
    stats.detected += e.outcome == Outcome::kDetected;
    stats.target += e.outcome == Outcome::kTarget;
    stats.timeout += e.outcome == Outcome::kTimeout;
    stats.terminated += e.outcome == Outcome::kTerminated;
  }
  stats.returns = common::Summarize(returns);
  if (!episodes.empty()) {
    stats.length_mean = length_sum / static_cast<double>(episodes.size());
    std::sort(closest.begin(), closest.end());
    ClosestApproach& c = stats.closest;
    c.mean = common::Summarize(closest).mean;
    c.p10 = common::SortedQuantile(closest, 0.1);
    c.median = common::SortedQuantile(closest, 0.5);
    c.p90 = common::SortedQuantile(closest, 0.9);
    for (size_t k = 0; k < std::size(kClosestApproachThresholds); ++k) {
      const auto below = std::lower_bound(closest.begin(), closest.end(), kClosestApproachThresholds[k]);
      c.below[k] = static_cast<double>(below - closest.begin()) / static_cast<double>(closest.size());
    }
  }
  return stats;
}

}  // namespace desac::env
