// Does training work? With the radar off, a short run must teach the
// deterministic policy to reach the target far more often than chance; on
// Pendulum-v1, SAC must swing the pendulum up.
#include <filesystem>
#include <iostream>
#include <vector>

#include "common/random.h"
#include "env/pendulum_env.h"
#include "env/rollout.h"
#include "eval/evaluation.h"
#include "gtest/gtest.h"
#include "job/trainer.h"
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
double RandomPendulumReturn(int64_t episodes) {
  env::PendulumVecEnv envs = *env::PendulumVecEnv::Create({}, episodes, 4242);
  common::Random random(7);
  std::vector<float> actions(episodes);
  double sum = 0;
  for (int t = 0; t < 200; ++t) {
    for (float& a : actions) a = static_cast<float>(2 * random.Uniform() - 1);
    envs.Step(actions.data());
  }
  for (int64_t i = 0; i < episodes; ++i) sum += envs.final_returns()[i];  // all truncated at step 200
  return sum / episodes;
}

// SAC with the pendulum preset at 8,000 of its 20,000 updates swings the
// pendulum up: a mean return far from random torques' (about -1,200).
TEST(Learning, SacSwingsUpPendulum) {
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
  EvalOptions eval;
  eval.env = o.env;
  eval.episodes = 100;
  eval.seed = 4242;  // not the training seeds
  eval.threads = 2;
  const double learned = EvaluateCheckpoint(dir + "/checkpoint.pt", eval)->stats.returns.mean;
  const double random = RandomPendulumReturn(100);
  std::cout << "pendulum mean return: learned " << learned << ", random torques " << random << "\n";
  EXPECT_LT(random, -900);
  EXPECT_GT(learned, -400);
}

}  // namespace
}  // namespace desac::job
