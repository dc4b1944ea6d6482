// Does training work? With the radar off, a short run must teach the
// deterministic policy to reach the target far more often than chance; on
// Pendulum-v1, SAC must swing the pendulum up.
#include <cmath>
#include <filesystem>
#include <functional>
#include <iostream>
#include <vector>

#include "common/random.h"
#include "env/pendulum_env.h"
#include "env/rollout.h"
#include "eval/evaluation.h"
#include "gtest/gtest.h"
#include "job/trainer.h"
#include "model/agent.h"
#include "tests/exact_detection.h"

namespace desac::job {
namespace {

using eval::EvalOptions;
using eval::EvalResult;
using learner::Learner;
using learner::LearnerOptions;

constexpr float kRadarOff = 1e-6f;  // p_d = exp(-d^2 / 1e-6): nil beyond 0.01 nmi
constexpr int kEpisodes = 200;

EvalResult TrainAndEvaluate(model::Algo algo, int64_t updates, const std::string& name) {
  TrainOptions o = *PresetOptions("fast");
  o.learner.network.algo = algo;
  o.updates = updates;
  o.curriculum = "1e-06";
  o.eval_episodes = 0;
  o.log_every = updates;
  const std::string dir = ::testing::TempDir() + name;
  std::filesystem::remove_all(dir);
  std::unique_ptr<Trainer> trainer = *Trainer::Create(o, dir, false);
  EXPECT_TRUE(trainer->Run(nullptr).ok());
  EvalOptions eval;
  eval.env.radar.detection_scale = kRadarOff;
  eval.episodes = kEpisodes;
  eval.seed = 4242;  // not the training seeds
  eval.threads = 2;
  return *EvaluateCheckpoint(dir + "/checkpoint.pt", eval);
}

double RandomPolicyTargetRate() {
  env::ScriptedRolloutOptions random;
  random.policy = env::ScriptedPolicy::kRandom;
  random.env.radar.detection_scale = kRadarOff;
  random.episodes = kEpisodes;
  random.seed = 4242;
  return env::SummarizeEpisodes(*env::RunScriptedEpisodes(random)).target_rate();
}

void ExpectLearned(const EvalResult& learned) {
  const double chance = RandomPolicyTargetRate();
  std::cout << "target rate: learned " << learned.stats.target_rate() << ", random policy " << chance << "\n";
  EXPECT_GE(learned.stats.target_rate(), 0.8);
  // Far above a uniformly random policy (about 0.4 here: a random walk of the
  // heading often drifts west within 500 steps), by 4 binomial sigmas.
  EXPECT_GT(learned.stats.target_rate(), chance + testing::FourSigma(chance, kEpisodes));
}

TEST(Learning, SacReachesTheTargetWithTheRadarOff) {
  ExpectLearned(TrainAndEvaluate(model::Algo::kSac, 10'000, "learning_sac"));
}

TEST(Learning, DesacReachesTheTargetWithTheRadarOff) {
  ExpectLearned(TrainAndEvaluate(model::Algo::kDesac, 10'000, "learning_desac"));
}

// Mean return of uniformly random torques over `episodes` pendulum episodes.
// Whether an episode ends upright: at its last step (200) within 22.5 degrees
// of the top, cos(theta) >= cos(pi / 8), and turning slower than 1 rad/s.
bool EndsUpright(const float* final_observation) {
  return final_observation[0] >= std::cos(M_PI / 8) && std::fabs(final_observation[2]) <= 1.0f;
}

struct PendulumFlights {
  double mean_return = 0;
  int upright = 0;  // episodes that end upright
};

// `episodes` pendulum episodes from seed 4242 (not a training seed), each
// step's torques from `act` (observations [n, 3] to actions [n, 1]).
PendulumFlights FlyPendulum(int64_t episodes, const std::function<void(const float*, int64_t, float*)>& act) {
  env::PendulumVecEnv envs = *env::PendulumVecEnv::Create({}, episodes, 4242);
  std::vector<float> actions(episodes);
  for (int t = 0; t < 200; ++t) {
    act(envs.observations(), episodes, actions.data());
    envs.Step(actions.data());
  }
  PendulumFlights f;
  for (int64_t i = 0; i < episodes; ++i) {  // all truncated at step 200, together
    f.mean_return += envs.final_returns()[i] / episodes;
    f.upright += EndsUpright(envs.final_observations() + 3 * i);
  }
  return f;
}

// P(X >= k) for X ~ Binomial(n, p), summed exactly.
double BinomialTail(int n, double p, int k) {
  double tail = 0;
  for (int x = k; x <= n; ++x)
    tail += std::exp(std::lgamma(n + 1) - std::lgamma(x + 1) - std::lgamma(n - x + 1) + x * std::log(p) +
                     (n - x) * std::log1p(-p));
  return tail;
}

// SAC with the pendulum preset at 8,000 of its 20,000 updates swings the
// pendulum up and holds it: at least 90 of 100 episodes end upright, where
// random torques end upright in under 5% (measured here on 10,000 episodes;
// were the policy no better, 90 or more of 100 would have a chance below
// 1e-9), and the mean return is above -300 (the repo's pendulum runs: -139 to
// -225 at 5,000 updates). Measured: 100 of 100 upright, mean return -157;
// random torques 1.6% upright, -1,227. A learner whose critics learn at 0.26
// of their rate gets 76 upright and -385, which a bound of -400 alone passed.
TEST(Learning, SacSwingsUpPendulumAndHoldsItUpright) {
  common::Random random(7);
  const PendulumFlights chance = FlyPendulum(10'000, [&](const float*, int64_t n, float* actions) {
    for (int64_t i = 0; i < n; ++i) actions[i] = static_cast<float>(2 * random.Uniform() - 1);
  });
  const double chance_share = chance.upright / 10'000.0;
  ASSERT_LT(chance_share, 0.05);
  constexpr int kUprightOfHundred = 90;
  ASSERT_LT(BinomialTail(100, 0.05, kUprightOfHundred), 1e-9);

  TrainOptions o = *PresetOptions("pendulum");
  o.learner.network.algo = model::Algo::kSac;
  o.updates = 8'000;
  o.eval_every = 0;
  o.eval_episodes = 0;
  o.log_every = o.updates;
  const std::string dir = ::testing::TempDir() + "learning_pendulum";
  std::filesystem::remove_all(dir);
  std::unique_ptr<Trainer> trainer = *Trainer::Create(o, dir, false);
  ASSERT_TRUE(trainer->Run(nullptr).ok());
  std::unique_ptr<model::Agent> agent = *model::Agent::Load(dir + "/checkpoint.pt", 1);
  const PendulumFlights learned = FlyPendulum(
      100, [&](const float* obs, int64_t n, float* actions) { agent->Act(obs, n, /*deterministic=*/true, actions); });
  std::cout << "pendulum: learned " << learned.upright << " of 100 upright, mean return " << learned.mean_return
            << "; random torques " << chance_share * 100 << "% upright, mean return " << chance.mean_return << "\n";
  RecordProperty("upright_of_100", learned.upright);
  EXPECT_GE(learned.upright, kUprightOfHundred);
  EXPECT_GT(learned.mean_return, -300);
  EXPECT_LT(chance.mean_return, -900);
}

}  // namespace
}  // namespace desac::job
