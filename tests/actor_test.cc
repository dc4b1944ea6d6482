// ActorCore: what both the actor threads of `desac train` and `desac actor`
// produce, so equal seeds and ids must give equal streams.
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "actor/actor_core.h"
#include "actor/actor_loop.h"
#include "common/random.h"
#include "env/pendulum_env.h"
#include "gtest/gtest.h"
#include "model/eigen_policy.h"

namespace desac::actor {
namespace {

ActorCoreOptions Options(int id) {
  ActorCoreOptions o;
  o.network.observation_size = 5;  // the radar's
  o.network.action_size = 1;
  o.network.hidden = 8;
  o.envs = 4;
  o.seed = 7;
  o.id = id;
  return o;
}

// The actor network of Options() (5 -> 8 -> 8 -> 2, or `observations` -> ...)
// with weights from `seed`.
model::WeightsSnapshot PolicyWeights(uint64_t seed, int64_t version, int64_t observations = 5) {
  common::Random random(seed);
  model::WeightsSnapshot w;
  w.version = version;
  const auto add = [&](const std::string& name, std::vector<int64_t> shape) {
    int64_t count = 1;
    for (int64_t d : shape) count *= d;
    std::vector<float> values(count);
    for (float& v : values) v = random.Uniform(-0.5f, 0.5f);
    w.tensors.push_back({name, std::move(shape), std::move(values)});
  };
  add("trunk.0.weight", {8, observations});
  add("trunk.0.bias", {8});
  add("trunk.2.weight", {8, 8});
  add("trunk.2.bias", {8});
  add("head.weight", {2, 8});
  add("head.bias", {2});
  return w;
}

// Steps `steps` times with random actions; the transitions and episodes.
std::pair<replay::Transitions, std::vector<env::EpisodeRecord>> RandomSteps(int id, int steps) {
  std::unique_ptr<ActorCore> core = *ActorCore::Create(Options(id));
  replay::Transitions chunk(core->spec());
  std::vector<env::EpisodeRecord> ended;
  for (int i = 0; i < steps; ++i) EXPECT_TRUE(core->Step(/*random_actions=*/true, &chunk, &ended).ok());
  return {chunk, ended};
}

TEST(ActorCore, EqualSeedsAndIdsGiveEqualStreamsAndIdsDiffer) {
  const auto [a, a_ended] = RandomSteps(0, 300);
  const auto [b, b_ended] = RandomSteps(0, 300);
  const auto [c, c_ended] = RandomSteps(1, 300);
  ASSERT_EQ(a.size(), 4 * 300);
  EXPECT_EQ(a.observations, b.observations);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.rewards, b.rewards);
  EXPECT_EQ(a_ended.size(), b_ended.size());
  EXPECT_NE(a.actions, c.actions);
  for (float x : a.actions) EXPECT_TRUE(x >= -1.0f && x <= 1.0f);
  for (int64_t v : a.versions) EXPECT_EQ(v, 0);  // no policy applied yet
  EXPECT_FALSE(a_ended.empty());
  int terminal = 0;
  for (uint8_t t : a.terminated) terminal += t;
  int terminal_episodes = 0;
  for (const env::EpisodeRecord& e : a_ended) terminal_episodes += env::IsTerminal(e.outcome);
  EXPECT_EQ(terminal, terminal_episodes);  // one terminal transition per terminal episode
}

// Past T = 500 steps: every transition equals a RadarEnv replayed with the
// same seed and actions, so a timeout is stored as not terminated (it
// bootstraps) with its real last observation, and the env's next transition
// starts a new episode.
TEST(ActorCore, StoresTimeoutsAsNotTerminatedWithTheirLastObservation) {
  ActorCoreOptions o = Options(0);
  o.envs = 8;
  std::unique_ptr<ActorCore> core = *ActorCore::Create(o);
  replay::Transitions chunk(core->spec());
  std::vector<env::EpisodeRecord> ended;
  const int steps = 1100;
  for (int t = 0; t < steps; ++t) ASSERT_TRUE(core->Step(/*random_actions=*/true, &chunk, &ended).ok());
  int timeouts = 0, terminals = 0;
  for (int i = 0; i < o.envs; ++i) {
    env::RadarEnv replay = *env::RadarEnv::Create(o.env.radar, env::EnvSeed(o.seed, o.id, i));
    env::Observation obs = replay.Reset();
    for (int t = 0; t < steps; ++t) {
      const int64_t row = int64_t{t} * o.envs + i;
      const float* stored = &chunk.observations[row * env::kRadarObservationSize];
      ASSERT_TRUE(std::equal(obs.begin(), obs.end(), stored)) << "env " << i << ", step " << t;
      const env::StepResult r = replay.Step(chunk.actions[row]);
      const float* next = &chunk.next_observations[row * env::kRadarObservationSize];
      ASSERT_TRUE(std::equal(r.observation.begin(), r.observation.end(), next)) << "env " << i << ", step " << t;
      ASSERT_EQ(chunk.rewards[row], r.reward);
      ASSERT_EQ(chunk.terminated[row] != 0, env::IsTerminal(r.outcome)) << "env " << i << ", step " << t;
      if (r.outcome == env::Outcome::kTimeout) {
        ++timeouts;
        EXPECT_EQ(replay.steps(), 500);
        EXPECT_EQ(chunk.terminated[row], 0);
      }
      terminals += env::IsTerminal(r.outcome);
      obs = r.done() ? replay.Reset() : r.observation;
    }
  }
  // Random headings from (45, 0) often wander for 500 steps.
  EXPECT_GT(timeouts, 0);
  EXPECT_GT(terminals, 0);
  int recorded_timeouts = 0;
  for (const env::EpisodeRecord& e : ended) {
    if (e.outcome == env::Outcome::kTimeout) {
      ++recorded_timeouts;
      EXPECT_EQ(e.length, 500);
    }
  }
  EXPECT_EQ(recorded_timeouts, timeouts);
}

// Environments made elsewhere: the registry's pendulum, failing at its third
// step as a Python environment that raised would.
class FailingAtThirdStep final : public env::BatchEnv {
 public:
  explicit FailingAtThirdStep(int n) : inner_(*env::PendulumVecEnv::Create({}, n, 7)) {}
  const EnvSpec& spec() const override { return inner_.spec(); }
  int64_t size() const override { return inner_.size(); }
  void Step(const float* actions) override {
    if (++steps_ == 3) status_ = absl::InternalError("the environment's step raised ValueError: boom");
    inner_.Step(actions);
  }
  absl::Status CheckParameters(const EnvParameters& p) const override { return inner_.CheckParameters(p); }
  absl::Status SetParameters(const EnvParameters& p) override { return inner_.SetParameters(p); }
  absl::Status status() const override { return status_; }
  const float* observations() const override { return inner_.observations(); }
  const float* rewards() const override { return inner_.rewards(); }
  const env::Outcome* outcomes() const override { return inner_.outcomes(); }
  const uint8_t* terminated() const override { return inner_.terminated(); }
  const float* final_observations() const override { return inner_.final_observations(); }
  const double* final_returns() const override { return inner_.final_returns(); }
  const int32_t* final_lengths() const override { return inner_.final_lengths(); }

 private:
  env::PendulumVecEnv inner_;
  int steps_ = 0;
  absl::Status status_;
};

TEST(ActorCore, StepsEnvironmentsMadeElsewhereAndStopsAtTheirError) {
  ActorCoreOptions o = Options(0);
  o.network.observation_size = 3;      // the pendulum's
  o.env.name = "not-in-the-registry";  // not used with environments given
  EXPECT_EQ(ActorCore::Create(o, std::make_unique<FailingAtThirdStep>(5)).status().message(),
            "actor envs is 4, but the environment holds 5");
  std::unique_ptr<ActorCore> core = *ActorCore::Create(o, std::make_unique<FailingAtThirdStep>(4));
  replay::Transitions chunk(core->spec());
  std::vector<env::EpisodeRecord> ended;
  ASSERT_TRUE(core->Step(/*random_actions=*/true, &chunk, &ended).ok());
  ASSERT_TRUE(core->Step(/*random_actions=*/true, &chunk, &ended).ok());
  const absl::Status failed = core->Step(/*random_actions=*/true, &chunk, &ended);
  EXPECT_EQ(failed.message(), "the environment's step raised ValueError: boom");
  EXPECT_EQ(chunk.size(), 8);  // the failed step appended nothing
  o.network.observation_size = 5;
  EXPECT_FALSE(ActorCore::Create(o, std::make_unique<FailingAtThirdStep>(4)).ok());  // 3 observations, not 5
}

TEST(ActorCore, RefusesWeightsOrParametersThatDoNotFitAndKeepsItsPolicy) {
  std::unique_ptr<ActorCore> core = *ActorCore::Create(Options(0));
  EXPECT_EQ(core->spec(), (EnvSpec{"radar", 5, 1}));
  model::WeightsSnapshot wrong;
  wrong.version = 5;
  wrong.tensors.push_back({"nope", {1}, {0.0f}});
  EXPECT_EQ(core->SetPolicy(wrong, {{"detection_scale", 4.0f}}).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(core->policy_version(), 0);
  EXPECT_EQ(core->SetPolicy(model::WeightsSnapshot{}, {{"detection_scale", 0.0f}}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(core->SetPolicy(model::WeightsSnapshot{}, {{"wind", 1.0f}}).code(), absl::StatusCode::kInvalidArgument);
  ActorCoreOptions bad = Options(0);
  bad.envs = 0;
  EXPECT_EQ(ActorCore::Create(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad = Options(0);
  bad.env_step_cost_us = -1;
  EXPECT_EQ(ActorCore::Create(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad = Options(0);
  bad.network.observation_size = 4;  // not the radar's
  const absl::Status shape = ActorCore::Create(bad).status();
  EXPECT_EQ(shape.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(shape.message().find("'radar' has observations of 5"), std::string::npos) << shape;
  bad = Options(0);
  bad.env.name = "cartpole";
  EXPECT_EQ(ActorCore::Create(bad).status().code(), absl::StatusCode::kInvalidArgument);
}

// The policy's samples are tanh(mu + exp(log_std) z): with mu and log_std
// recomputed from the same weights (EigenPolicy), z = (atanh(a) - mu) /
// exp(log_std) must be standard normal (mean 0, variance 1 within 5 standard
// errors of 16,000 draws), and every stored transition carries the version.
TEST(ActorCore, SamplesThePolicyWithStandardNormalNoiseAndStampsItsVersion) {
  ActorCoreOptions o = Options(0);
  o.envs = 16;
  std::unique_ptr<ActorCore> core = *ActorCore::Create(o);
  const model::WeightsSnapshot weights = PolicyWeights(3, 42);
  ASSERT_TRUE(core->SetPolicy(weights, {{"detection_scale", 9.0f}}).ok());
  EXPECT_EQ(core->policy_version(), 42);
  model::EigenPolicy policy = *model::EigenPolicy::FromWeights(o.network, weights);
  replay::Transitions chunk(core->spec());
  std::vector<env::EpisodeRecord> ended;
  for (int step = 0; step < 1000; ++step) ASSERT_TRUE(core->Step(/*random_actions=*/false, &chunk, &ended).ok());
  const int64_t n = chunk.size();
  ASSERT_EQ(n, 16000);
  std::vector<float> mu(n), log_std(n);
  policy.Forward(chunk.observations.data(), n, mu.data(), log_std.data());
  double sum = 0, squares = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double a = std::clamp<double>(chunk.actions[i], -1 + 1e-7, 1 - 1e-7);
    const double z = (std::atanh(a) - mu[i]) / std::exp(log_std[i]);
    sum += z;
    squares += z * z;
    ASSERT_EQ(chunk.versions[i], 42);
  }
  EXPECT_NEAR(sum / n, 0.0, 5.0 / std::sqrt(double(n)));
  EXPECT_NEAR(squares / n, 1.0, 5.0 * std::sqrt(2.0 / n));
  // The same seed and id give the same samples; before any policy the actor acts uniformly at random.
  std::unique_ptr<ActorCore> again = *ActorCore::Create(o);
  ASSERT_TRUE(again->SetPolicy(weights, {{"detection_scale", 9.0f}}).ok());
  replay::Transitions first(again->spec());
  ASSERT_TRUE(again->Step(false, &first, &ended).ok());
  EXPECT_TRUE(std::equal(first.actions.begin(), first.actions.end(), chunk.actions.begin()));
  EXPECT_EQ((*ActorCore::Create(o))->policy_version(), 0);
}

}  // namespace
}  // namespace desac::actor

namespace desac::actor {
namespace {

// K environments whose episodes are known from the seed: after Reset(s),
// environment i's lasts (s + i) % 5 + 1 steps and observes
// ((s + i) / 100, t / 100, 0, 0, 0) at its step t; its reward is the action
// taken. Later episodes last 7 steps. Records every Reset seed.
class SeededEpisodes final : public env::BatchEnv {
 public:
  explicit SeededEpisodes(int k)
      : k_(k),
        obs_(k * 5),
        final_obs_(k * 5),
        rewards_(k),
        returns_(k),
        final_returns_(k),
        outcomes_(k),
        terminated_(k),
        lengths_(k),
        final_lengths_(k),
        left_(k),
        seeds_(k) {
    (void)Reset(0);
    resets.clear();
  }
  absl::Status Reset(uint64_t seed) override {
    resets.push_back(seed);
    for (int i = 0; i < k_; ++i) {
      seeds_[i] = seed + i;
      left_[i] = static_cast<int>((seed + i) % 5 + 1);
      returns_[i] = 0;
      lengths_[i] = 0;
      Observe(i);
    }
    return absl::OkStatus();
  }
  void Step(const float* actions) override {
    for (int i = 0; i < k_; ++i) {
      rewards_[i] = actions[i];
      returns_[i] += actions[i];
      ++lengths_[i];
      outcomes_[i] = --left_[i] > 0 ? env::Outcome::kRunning : env::Outcome::kTimeout;
      if (outcomes_[i] == env::Outcome::kTimeout) {
        std::copy_n(&obs_[i * 5], 5, &final_obs_[i * 5]);
        final_returns_[i] = returns_[i];
        final_lengths_[i] = lengths_[i];
        left_[i] = 7;
        returns_[i] = 0;
        lengths_[i] = 0;
      }
      Observe(i);
    }
  }
  const EnvSpec& spec() const override { return spec_; }
  int64_t size() const override { return k_; }
  absl::Status CheckParameters(const EnvParameters&) const override { return absl::OkStatus(); }
  absl::Status SetParameters(const EnvParameters&) override { return absl::OkStatus(); }
  const float* observations() const override { return obs_.data(); }
  const float* rewards() const override { return rewards_.data(); }
  const env::Outcome* outcomes() const override { return outcomes_.data(); }
  const uint8_t* terminated() const override { return terminated_.data(); }
  const float* final_observations() const override { return final_obs_.data(); }
  const double* final_returns() const override { return final_returns_.data(); }
  const int32_t* final_lengths() const override { return final_lengths_.data(); }

  std::vector<uint64_t> resets;

 private:
  void Observe(int i) {
    obs_[i * 5] = static_cast<float>(seeds_[i]) / 100.0f;
    obs_[i * 5 + 1] = static_cast<float>(lengths_[i]) / 100.0f;
  }

  const int k_;
  const EnvSpec spec_{"seeded", 5, 1};
  std::vector<float> obs_, final_obs_, rewards_;
  std::vector<double> returns_, final_returns_;
  std::vector<env::Outcome> outcomes_;
  std::vector<uint8_t> terminated_;
  std::vector<int32_t> lengths_, final_lengths_;
  std::vector<int> left_;
  std::vector<uint64_t> seeds_;
};

// Episode j of an evaluation from seed s is the one of seed s + j whatever
// K: its length and its return, the sum of tanh(mu) at its observations,
// computed here row by row; the rounds' surplus is flown and not kept, and
// training restarts from a seed of the request, below 2^31.
TEST(ActorCore, EvaluatesEpisodesOfTheRequestsSeedsWithTheDeterministicPolicy) {
  const ActorCoreOptions o = Options(0);
  auto made = std::make_unique<SeededEpisodes>(4);
  SeededEpisodes* envs = made.get();
  std::unique_ptr<ActorCore> core = *ActorCore::Create(o, std::move(made));
  std::vector<env::EpisodeRecord> episodes;
  EXPECT_EQ(core->Evaluate({5, 6, 10}, &episodes).code(), absl::StatusCode::kFailedPrecondition);

  const model::WeightsSnapshot weights = PolicyWeights(3, 42);
  ASSERT_TRUE(core->SetPolicy(weights, {}).ok());
  ASSERT_TRUE(core->Evaluate({5, 6, 10}, &episodes).ok());
  model::EigenPolicy policy = *model::EigenPolicy::FromWeights(o.network, weights);
  ASSERT_EQ(episodes.size(), 6u);
  for (int j = 0; j < 6; ++j) {
    const int length = (10 + j) % 5 + 1;
    double expected = 0;
    for (int t = 0; t < length; ++t) {
      const float obs[5] = {static_cast<float>(10 + j) / 100.0f, static_cast<float>(t) / 100.0f, 0, 0, 0};
      float action = 0;
      policy.ActDeterministic(obs, 1, &action);
      expected += action;
    }
    EXPECT_EQ(episodes[j].length, length) << j;
    EXPECT_NEAR(episodes[j].episode_return, expected, 1e-5) << j;
    EXPECT_EQ(episodes[j].outcome, env::Outcome::kTimeout);
  }
  ASSERT_EQ(envs->resets.size(), 3u);
  EXPECT_EQ(envs->resets[0], 10u);
  EXPECT_EQ(envs->resets[1], 14u);
  EXPECT_LT(envs->resets[2], uint64_t{1} << 31);

  // The same request again: the same episodes and training seed; another request id, another training seed.
  std::vector<env::EpisodeRecord> again;
  ASSERT_TRUE(core->Evaluate({5, 6, 10}, &again).ok());
  for (int j = 0; j < 6; ++j) EXPECT_EQ(again[j].episode_return, episodes[j].episode_return);
  EXPECT_EQ(envs->resets[5], envs->resets[2]);
  ASSERT_TRUE(core->Evaluate({6, 1, 10}, &again).ok());
  EXPECT_EQ(again.size(), 1u);
  EXPECT_NE(envs->resets.back(), envs->resets[2]);

  // Environments that cannot be reset with a seed say so.
  ActorCoreOptions p = o;
  p.network.observation_size = 3;
  std::unique_ptr<ActorCore> pendulum = *ActorCore::Create(p, std::make_unique<FailingAtThirdStep>(4));
  ASSERT_TRUE(pendulum->SetPolicy(PolicyWeights(3, 1, /*observations=*/3), {}).ok());
  EXPECT_EQ(pendulum->Evaluate({1, 2, 0}, &again).message(), "environment pendulum cannot be reset with a seed");
}

// The built-in pendulum takes seeds as a Gymnasium vector env does, so an
// evaluation's episode j is seed + j's whatever K: K = 4 and K = 3 fly the
// same seven episodes (to the float rounding of a policy batch's size).
TEST(ActorCore, APendulumEvaluationDoesNotDependOnTheNumberOfEnvironments) {
  std::vector<std::vector<env::EpisodeRecord>> runs;
  for (int k : {4, 3}) {
    ActorCoreOptions o = Options(0);
    o.network.observation_size = 3;
    o.env.name = "pendulum";
    o.envs = k;
    std::unique_ptr<ActorCore> core = *ActorCore::Create(o);
    ASSERT_TRUE(core->SetPolicy(PolicyWeights(3, 1, /*observations=*/3), {}).ok());
    runs.emplace_back();
    ASSERT_TRUE(core->Evaluate({7, 7, 500}, &runs.back()).ok());
  }
  ASSERT_EQ(runs[0].size(), 7u);
  for (int j = 0; j < 7; ++j) {
    EXPECT_EQ(runs[0][j].length, 200);
    // The batched policy rounds by batch size: equal to float precision over 200 steps.
    EXPECT_NEAR(runs[0][j].episode_return, runs[1][j].episode_return, 1e-6 * std::abs(runs[0][j].episode_return)) << j;
  }
  // Episode j starts where a pendulum run of seed 500 + j starts.
  env::PendulumVecEnv fresh = *env::PendulumVecEnv::Create({}, 1, 503);
  env::PendulumVecEnv reset = *env::PendulumVecEnv::Create({}, 4, 1);
  ASSERT_TRUE(reset.Reset(500).ok());
  EXPECT_TRUE(std::equal(fresh.observations(), fresh.observations() + 3, reset.observations() + 9));
}

// The loop answers a policy's evaluation request once, however long that
// policy stays the newest, and its episodes reach neither the sink nor the
// training counts.
TEST(ActorLoop, AnswersAnEvaluationRequestOnceAndKeepsItsStepsOutOfTraining) {
  class OnePolicy final : public PolicySource {
   public:
    explicit OnePolicy(Policy p) : p_(std::move(p)) {}
    absl::StatusOr<std::optional<Policy>> Newest(int64_t applied) override {
      if (++calls_ > 50) return absl::CancelledError("done");
      if (applied == p_.serial) return std::nullopt;
      return p_;
    }

   private:
    Policy p_;
    int calls_ = 0;
  };
  class CountingSink final : public TransitionSink {
   public:
    absl::Status Put(const replay::Transitions& chunk) override {
      transitions += chunk.size();
      return absl::OkStatus();
    }
    int64_t transitions = 0;
  };
  class Recorder final : public EpisodeReporter {
   public:
    absl::Status Record(int64_t steps, const std::vector<env::EpisodeRecord>&) override {
      env_steps += steps;
      return absl::OkStatus();
    }
    absl::Status RecordEvaluation(int64_t id, const std::vector<env::EpisodeRecord>& episodes) override {
      evaluations.emplace_back(id, episodes.size());
      return absl::OkStatus();
    }
    int64_t env_steps = 0;
    std::vector<std::pair<int64_t, size_t>> evaluations;
  };
  Policy p;
  p.weights = std::make_shared<const model::WeightsSnapshot>(PolicyWeights(3, 9));
  p.evaluation = EvaluationRequest{9, 5, 100};
  p.serial = 1;
  OnePolicy source(p);
  CountingSink sink;
  Recorder reporter;
  std::unique_ptr<ActorCore> core = *ActorCore::Create(Options(0), std::make_unique<SeededEpisodes>(4));
  ASSERT_TRUE(actor::Run(*core, source, sink, reporter, /*chunk_transitions=*/4).ok());
  EXPECT_EQ(reporter.evaluations, (std::vector<std::pair<int64_t, size_t>>{{9, 5}}));
  EXPECT_EQ(reporter.env_steps, 50 * 4);  // one step after each of the 50 calls before the cancel
  EXPECT_EQ(sink.transitions, 50 * 4);
}

}  // namespace
}  // namespace desac::actor
