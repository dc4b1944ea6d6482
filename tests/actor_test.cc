// ActorCore: what both the actor threads of `desac train` and `desac actor`
// produce, so equal seeds and ids must give equal streams.
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "actor/actor_core.h"
#include "common/random.h"
#include "env/pendulum_env.h"
#include "gtest/gtest.h"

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

// The actor network of Options() (5 -> 8 -> 8 -> 2) with weights from `seed`.
model::WeightsSnapshot PolicyWeights(uint64_t seed, int64_t version) {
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
  add("trunk.0.weight", {8, 5});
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
