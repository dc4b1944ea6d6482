#include <algorithm>
#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "common/random.h"
#include "env/env_file.h"
#include "env/pendulum_env.h"
#include "env/radar_env.h"
#include "env/registry.h"
#include "env/rollout.h"
#include "env/vec_env.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/exact_detection.h"

namespace desac::env {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kV = 1.0 / 3.0;
constexpr double kTurn = 6.0 * kDeg;

RadarEnv MakeEnv(RadarEnvOptions options, uint64_t seed = 7) {
  absl::StatusOr<RadarEnv> env = RadarEnv::Create(options, seed);
  EXPECT_TRUE(env.ok()) << env.status();
  return *env;
}

RadarEnvOptions WithHeading(double radians) {
  RadarEnvOptions o;
  o.start_heading = static_cast<float>(radians);
  return o;
}

TEST(RadarEnvOptions, DefaultsAreEnvMd) {
  const RadarEnvOptions o;
  EXPECT_TRUE(o.Validate().ok());
  EXPECT_EQ(o.start_x, 45.0f);
  EXPECT_EQ(o.start_y, 0.0f);
  EXPECT_FALSE(o.start_heading.has_value());
  EXPECT_FLOAT_EQ(o.speed, 1.0f / 3.0f);
  EXPECT_FLOAT_EQ(o.max_turn, 6.0 * kDeg);
  EXPECT_EQ(o.radar_x, 20.0f);
  EXPECT_EQ(o.radar_y, 0.0f);
  EXPECT_EQ(o.detection_scale, 9.0f);
  EXPECT_EQ(o.distance_reward_scale, 0.05f);
  EXPECT_EQ(o.distance_reward_width, 100.0f);
  EXPECT_EQ(o.target_reward, 100.0f);
  EXPECT_EQ(o.time_limit, 500);
}

// ENV.md's suprema by hand: a step gives at most 0.05 + 100, an episode at
// most 500 x 0.05 + 100; positions stay within 45 + 500 / 3 nmi of the origin,
// so the radar distance within that + 20, and observations divide by 45.
TEST(OutputBounds, HandComputedAndNeverExceededByRandomFlight) {
  const OutputBounds b = OutputBoundsOf(RadarEnvOptions{});
  EXPECT_NEAR(b.max_reward, 100.05, 1e-6);
  EXPECT_NEAR(b.max_return, 125.0, 1e-5);
  EXPECT_NEAR(b.max_abs_observation, (45.0 + 500.0 / 3.0 + 20.0) / 45.0, 1e-6);
  EXPECT_EQ(b.time_limit, 500);
  ScriptedRolloutOptions random;
  random.policy = ScriptedPolicy::kRandom;
  random.episodes = 2000;
  random.seed = 11;
  const absl::StatusOr<std::vector<EpisodeRecord>> episodes = RunScriptedEpisodes(random);
  ASSERT_TRUE(episodes.ok());
  for (const EpisodeRecord& e : *episodes) {
    EXPECT_GE(e.episode_return, 0.0);
    EXPECT_LE(e.episode_return, b.max_return);
    EXPECT_GE(e.length, 1);
    EXPECT_LE(e.length, b.time_limit);
  }
}

TEST(RadarEnvOptions, ValidateNamesTheBadField) {
  RadarEnvOptions o;
  o.detection_scale = 0.0f;
  absl::Status s = o.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("detection_scale"), std::string::npos) << s;
  o = RadarEnvOptions{};
  o.time_limit = 0;
  EXPECT_NE(o.Validate().message().find("time_limit"), std::string::npos);
  o = RadarEnvOptions{};
  o.start_heading = NAN;
  EXPECT_NE(o.Validate().message().find("start_heading"), std::string::npos);
  EXPECT_FALSE(RadarEnv::Create(o, 1).ok());
  EXPECT_FALSE(VecEnv::Create(RadarEnvOptions{}, 0, 1).ok());
}

TEST(RadarEnv, FirstObservationIsHandComputed) {
  RadarEnv env = MakeEnv(WithHeading(-kPi / 2));
  const Observation obs = env.Reset();
  EXPECT_FLOAT_EQ(obs[0], 1.0f);
  EXPECT_FLOAT_EQ(obs[1], 0.0f);
  EXPECT_NEAR(obs[2], -1.0f, 1e-7);
  EXPECT_NEAR(obs[3], 0.0f, 1e-7);
  EXPECT_FLOAT_EQ(obs[4], 25.0f / 45.0f);
}

TEST(RadarEnv, TurnRightThenMove) {
  RadarEnv env = MakeEnv(WithHeading(0.0));  // due north
  env.Reset();
  const StepResult r = env.Step(1.0f);
  EXPECT_NEAR(env.heading(), kTurn, 1e-7);
  EXPECT_NEAR(env.x(), 45.0 + kV * std::sin(kTurn), 1e-5);
  EXPECT_NEAR(env.y(), kV * std::cos(kTurn), 1e-6);
  EXPECT_EQ(env.steps(), 1);
  EXPECT_EQ(r.outcome, Outcome::kRunning);
  EXPECT_NEAR(r.observation[0], (45.0 + kV * std::sin(kTurn)) / 45.0, 1e-6);
  EXPECT_NEAR(r.observation[1], kV * std::cos(kTurn) / 45.0, 1e-7);
  EXPECT_NEAR(r.observation[2], std::sin(kTurn), 1e-7);
  EXPECT_NEAR(r.observation[3], std::cos(kTurn), 1e-7);
  const double d = std::hypot(45.0 + kV * std::sin(kTurn) - 20.0, kV * std::cos(kTurn));
  EXPECT_NEAR(r.observation[4], d / 45.0, 1e-6);
}

TEST(RadarEnv, TurnRateAndHiddenDistanceAreOptions) {
  RadarEnvOptions o = WithHeading(0.0);  // due north
  o.max_turn = static_cast<float>(2.0 * kDeg);
  o.observe_radar_distance = false;
  RadarEnv env = MakeEnv(o);
  EXPECT_EQ(env.Reset()[4], 0.0f);
  const StepResult r = env.Step(1.0f);
  EXPECT_NEAR(env.heading(), 2.0 * kDeg, 1e-7);
  EXPECT_NEAR(env.x(), 45.0 + kV * std::sin(2.0 * kDeg), 1e-5);
  EXPECT_EQ(r.observation[4], 0.0f);
  EXPECT_NEAR(r.observation[0], (45.0 + kV * std::sin(2.0 * kDeg)) / 45.0, 1e-6);  // the position stays
  // VecEnv writes the same.
  VecEnv vec = *VecEnv::Create(o, 3, 1);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(vec.observations()[i * kRadarObservationSize + 4], 0.0f);
  float obs[kRadarObservationSize];
  WriteRadarObservation(o, 30.0f, 0.0f, 0.0f, obs);
  EXPECT_EQ(obs[4], 0.0f);
  WriteRadarObservation(RadarEnvOptions{}, 30.0f, 0.0f, 0.0f, obs);
  EXPECT_FLOAT_EQ(obs[4], 10.0f / 45.0f);
}

TEST(ClosestApproach, OfHandComputedFlights) {
  // Due west from (45, 10) at 1/3 nmi a step passes over x = 20 after 75
  // steps, 10 nmi north of the radar: the closest approach is 10.
  RadarEnvOptions o = WithHeading(-kPi / 2);
  o.start_y = 10.0f;
  o.detection_scale = 1e-30f;
  RadarEnv env = MakeEnv(o);
  env.Reset();
  EpisodeRecord rec;
  RecordStart(env, &rec);
  EXPECT_NEAR(rec.closest_radar_distance, std::hypot(25.0, 10.0), 1e-5);
  StepResult r;
  do {
    r = env.Step(0.0f);
    RecordStep(env, r, &rec);
  } while (!r.done());
  EXPECT_EQ(rec.outcome, Outcome::kTarget);
  EXPECT_NEAR(rec.length, 135, 1);  // 45 nmi at 1/3 a step, give or take float rounding
  EXPECT_NEAR(rec.closest_radar_distance, 10.0, 1e-4);
  // Cut after 30 steps at x = 35: the closest is where it stopped.
  o.time_limit = 30;
  env = MakeEnv(o);
  env.Reset();
  rec = EpisodeRecord{};
  RecordStart(env, &rec);
  do {
    r = env.Step(0.0f);
    RecordStep(env, r, &rec);
  } while (!r.done());
  EXPECT_EQ(rec.outcome, Outcome::kTimeout);
  EXPECT_NEAR(rec.closest_radar_distance, std::hypot(15.0, 10.0), 1e-4);
  // Statistics over five episodes passing at 5, 6, 6.5, 7 and 10 nmi.
  std::vector<EpisodeRecord> records;
  for (double d : {10.0, 6.5, 5.0, 7.0, 6.0}) records.push_back({0.0, 1, Outcome::kTarget, d});
  const EpisodeStats stats = SummarizeEpisodes(records);
  EXPECT_DOUBLE_EQ(stats.closest.mean, 6.9);
  EXPECT_DOUBLE_EQ(stats.closest.median, 6.5);
  EXPECT_DOUBLE_EQ(stats.closest.p10, 5.4);       // 5 + 0.4 (6 - 5)
  EXPECT_DOUBLE_EQ(stats.closest.p90, 8.8);       // 7 + 0.6 (10 - 7)
  EXPECT_DOUBLE_EQ(stats.closest.below[0], 0.2);  // 5 < 6
  EXPECT_DOUBLE_EQ(stats.closest.below[1], 0.4);  // 5, 6 < 6.5
  EXPECT_DOUBLE_EQ(stats.closest.below[2], 0.6);  // 5, 6, 6.5 < 7
}

// At (30, 0), 10 nmi east of the radar, "away" is due east (psi = pi/2).
TEST(TurnAwayFromRadar, TurnsTowardDueAwayAtFullRateAndHoldsIt) {
  const RadarEnvOptions o;
  const auto action = [&](float x, float y, double psi) {
    const float obs[5] = {x / 45.0f, y / 45.0f, static_cast<float>(std::sin(psi)), static_cast<float>(std::cos(psi)),
                          0.0f};
    return TurnAwayFromRadar(o, obs);
  };
  EXPECT_EQ(action(30, 0, 0.0), 1.0f);              // north: east is 90 degrees to the right
  EXPECT_EQ(action(30, 0, kPi), -1.0f);             // south: east is 90 degrees to the left
  EXPECT_NEAR(action(30, 0, kPi / 2), 0.0f, 1e-6);  // already flying away
  // 0.05 rad left of away: a right turn of 0.05 / (6 degrees) that ends on it.
  EXPECT_NEAR(action(30, 0, kPi / 2 - 0.05), 0.05 / kTurn, 1e-5);
  EXPECT_NEAR(action(30, 0, kPi / 2 + 0.05), -0.05 / kTurn, 1e-5);
  // North of the radar at (20, 10), away is due north: from east, turn left.
  EXPECT_EQ(action(20, 10, kPi / 2), -1.0f);
  EXPECT_NEAR(action(20, 10, 0.0), 0.0f, 1e-6);
  // Flown from (45, 0) heading north, the heading reaches the away bearing
  // (compass: atan2(east, north) of the offset from the radar) and tracks it.
  RadarEnv env = MakeEnv(WithHeading(0.0));
  Observation obs = env.Reset();
  for (int t = 0; t < 40; ++t) obs = env.Step(TurnAwayFromRadar(o, obs.data())).observation;
  EXPECT_NEAR(env.heading(), std::atan2(env.x() - 20.0, env.y()), 1e-3);
  EXPECT_GT(env.heading(), kPi / 2 - 0.2);  // about east, bent north by the turn's offset
}

TEST(RadarEnv, ActionsAreClippedToPlusMinusOne) {
  RadarEnv a = MakeEnv(WithHeading(0.3)), b = MakeEnv(WithHeading(0.3));
  a.Reset();
  b.Reset();
  a.Step(7.5f);
  b.Step(1.0f);
  EXPECT_EQ(a.heading(), b.heading());
  a.Step(-3.0f);
  b.Step(-1.0f);
  EXPECT_EQ(a.heading(), b.heading());
  EXPECT_NEAR(a.heading(), 0.3, 1e-6);
}

TEST(RadarEnv, HeadingWrapsAtPlusAndMinusPi) {
  RadarEnv east = MakeEnv(WithHeading(179.0 * kDeg));
  east.Reset();
  east.Step(1.0f);  // 185 degrees is -175
  EXPECT_NEAR(east.heading(), -175.0 * kDeg, 1e-6);
  RadarEnv west = MakeEnv(WithHeading(-179.0 * kDeg));
  west.Reset();
  west.Step(-1.0f);  // -185 degrees is 175
  EXPECT_NEAR(west.heading(), 175.0 * kDeg, 1e-6);
  EXPECT_FLOAT_EQ(WrapAngle(kPi), static_cast<float>(-kPi));
  EXPECT_FLOAT_EQ(WrapAngle(-kPi), static_cast<float>(-kPi));
  EXPECT_NEAR(WrapAngle(190.0 * kDeg), -170.0 * kDeg, 1e-6);
  EXPECT_NEAR(WrapAngle(-76.1 * kDeg + 4.0 * kPi), -76.1 * kDeg, 1e-6);
}

TEST(RadarEnv, DistanceRewardAtAGivenX) {
  for (double x0 : {3.0, 10.0, 45.0}) {
    RadarEnvOptions o = WithHeading(0.0);  // north: x stays put
    o.start_x = static_cast<float>(x0);
    o.detection_scale = 1e-30f;
    RadarEnv env = MakeEnv(o);
    env.Reset();
    const StepResult r = env.Step(0.0f);
    EXPECT_NEAR(r.reward, 0.05 * std::exp(-x0 * x0 / 100.0), 1e-7) << x0;
  }
}

TEST(RadarEnv, ReachingTheTargetPaysTheBonusAndIsTerminal) {
  RadarEnvOptions o = WithHeading(-kPi / 2);
  o.start_x = 0.2f;
  RadarEnv env = MakeEnv(o);
  env.Reset();
  const StepResult r = env.Step(0.0f);
  const double x = 0.2 - kV;
  EXPECT_EQ(r.outcome, Outcome::kTarget);
  EXPECT_TRUE(r.terminated());
  EXPECT_FALSE(r.truncated());
  EXPECT_NEAR(r.reward, 100.0 + 0.05 * std::exp(-x * x / 100.0), 1e-5);
}

TEST(RadarEnv, TimeLimitIsATruncationNotATerminal) {
  RadarEnvOptions o = WithHeading(0.0);
  o.time_limit = 3;
  o.detection_scale = 1e-30f;
  RadarEnv env = MakeEnv(o);
  env.Reset();
  EXPECT_EQ(env.Step(0.0f).outcome, Outcome::kRunning);
  EXPECT_EQ(env.Step(0.0f).outcome, Outcome::kRunning);
  const StepResult last = env.Step(0.0f);
  EXPECT_EQ(last.outcome, Outcome::kTimeout);
  EXPECT_TRUE(last.truncated());
  EXPECT_FALSE(last.terminated());
}

TEST(RadarEnv, DetectionIsCertainAtAHugeScaleAndKeepsTheStepsReward) {
  RadarEnvOptions o = WithHeading(0.0);
  o.detection_scale = 1e30f;  // p_d rounds to 1 everywhere
  RadarEnv env = MakeEnv(o);
  env.Reset();
  const StepResult r = env.Step(0.0f);
  EXPECT_EQ(r.outcome, Outcome::kDetected);
  EXPECT_TRUE(r.terminated());
  EXPECT_NEAR(r.reward, 0.05 * std::exp(-45.0 * 45.0 / 100.0), 1e-12);
}

TEST(RadarEnv, DetectionIsImpossibleAtATinyScaleEvenThroughTheCentre) {
  // One degree off due west (due west ties x = 0 at step 135 exactly), 0.44 nmi
  // from the radar centre.
  ScriptedRolloutOptions o;
  o.env.radar.start_heading = static_cast<float>(-89.0 * kDeg);
  o.episodes = 200;
  o.env.radar.detection_scale = 9.0f;
  EpisodeStats at_nine = SummarizeEpisodes(*RunScriptedEpisodes(o));
  EXPECT_EQ(at_nine.detected, 200);  // ENV.md: detected in essentially every episode
  o.env.radar.detection_scale = 1e-30f;
  EpisodeStats tiny = SummarizeEpisodes(*RunScriptedEpisodes(o));
  EXPECT_EQ(tiny.detected, 0);
  EXPECT_EQ(tiny.target, 200);
  // A clean westward run returns about 101.3 (Table 1's max is 101.31).
  const testing::ExactFlight exact = testing::ExactConstantFlight(-89.0 * kDeg, 0.0, 1e-30);
  EXPECT_NEAR(tiny.returns.mean, exact.clean_return, 1e-4);
  EXPECT_EQ(tiny.length_mean, exact.length);
}

TEST(RadarEnv, StraightFlightLengthMatchesTheGeometry) {
  const testing::ExactFlight exact = testing::ExactConstantFlight(-60.0 * kDeg, 0.0, 1e-30);
  ASSERT_EQ(exact.length, 156);  // 45 / (sin 60 / 3) = 155.9 steps
  RadarEnv env = MakeEnv(WithHeading(-60.0 * kDeg));
  env.Reset();
  StepResult r;
  do r = env.Step(0.0f);
  while (!r.done());
  EXPECT_EQ(r.outcome, Outcome::kTarget);
  EXPECT_EQ(env.steps(), exact.length);
}

TEST(RadarEnv, DetectionScaleChangeTakesEffectNextStep) {
  RadarEnv env = MakeEnv(WithHeading(0.0));
  env.Reset();
  env.set_detection_scale(1e-30f);
  EXPECT_EQ(env.Step(0.0f).outcome, Outcome::kRunning);
  env.set_detection_scale(1e30f);
  EXPECT_EQ(env.Step(0.0f).outcome, Outcome::kDetected);
}

TEST(RadarEnv, RandomStartHeadingIsUniform) {
  RadarEnv env = MakeEnv(RadarEnvOptions{}, 3);
  constexpr int kResets = 40'000;
  int bins[8] = {};
  for (int i = 0; i < kResets; ++i) {
    env.Reset();
    const float h = env.heading();
    ASSERT_GE(h, static_cast<float>(-kPi));
    ASSERT_LT(h, static_cast<float>(kPi));
    ++bins[std::min(7, static_cast<int>((h + kPi) / (2 * kPi) * 8))];
  }
  for (int count : bins) EXPECT_NEAR(count, kResets / 8.0, testing::FourSigma(1.0 / 8, kResets) * kResets);
}

// ENV.md's product formula, against 20,000 simulated episodes, within 4 sigma.
struct DetectionCase {
  double heading_degrees;
  double action;
  double sigma2;
};

class DetectionProbability : public ::testing::TestWithParam<DetectionCase> {};

TEST_P(DetectionProbability, MatchesTheExactProductFormula) {
  const DetectionCase c = GetParam();
  const double exact = testing::ExactConstantFlight(c.heading_degrees * kDeg, c.action, c.sigma2).detection_probability;
  ScriptedRolloutOptions o;
  o.env.radar.start_heading = static_cast<float>(c.heading_degrees * kDeg);
  o.env.radar.detection_scale = static_cast<float>(c.sigma2);
  o.action = static_cast<float>(c.action);
  o.episodes = 20'000;
  o.seed = 11;
  o.threads = 2;
  const EpisodeStats stats = SummarizeEpisodes(*RunScriptedEpisodes(o));
  ASSERT_GT(exact, 0.02);
  ASSERT_LT(exact, 0.98);
  EXPECT_NEAR(stats.detection_rate(), exact, testing::FourSigma(exact, o.episodes));
}

INSTANTIATE_TEST_SUITE_P(Flights, DetectionProbability,
                         ::testing::Values(DetectionCase{-76.1, 0.0, 9.0}, DetectionCase{-80.0, 0.0, 4.0},
                                           DetectionCase{-105.0, 0.0, 9.0}, DetectionCase{-60.0, -0.08, 9.0},
                                           DetectionCase{-50.0, -0.1, 9.0}, DetectionCase{-100.0, 0.03, 1.0}),
                         [](const ::testing::TestParamInfo<DetectionCase>& info) {
                           return "case" + std::to_string(info.index);
                         });

TEST(RandomHeadingDetection, MatchesTheFormulaAveragedOverHeadings) {
  const double exact = testing::ExactRandomHeadingDetection(0.0, 9.0);
  ScriptedRolloutOptions o;
  o.episodes = 20'000;
  o.seed = 5;
  const EpisodeStats stats = SummarizeEpisodes(*RunScriptedEpisodes(o));
  EXPECT_NEAR(stats.detection_rate(), exact, testing::FourSigma(exact, o.episodes));
}

TEST(ScriptedRollouts, SameSeedSameRecordsWhateverTheThreadCount) {
  ScriptedRolloutOptions o;
  o.policy = ScriptedPolicy::kRandom;
  o.episodes = 301;
  o.seed = 99;
  o.threads = 1;
  const std::vector<EpisodeRecord> one = *RunScriptedEpisodes(o);
  for (int threads : {2, 3, 8}) {
    o.threads = threads;
    const std::vector<EpisodeRecord> many = *RunScriptedEpisodes(o);
    ASSERT_EQ(many.size(), one.size());
    for (size_t e = 0; e < one.size(); ++e) {
      ASSERT_EQ(many[e].episode_return, one[e].episode_return) << threads << " threads, episode " << e;
      ASSERT_EQ(many[e].length, one[e].length);
      ASSERT_EQ(many[e].outcome, one[e].outcome);
    }
  }
  o.seed = 100;
  EXPECT_NE(RunScriptedEpisodes(o)->front().episode_return, one.front().episode_return);
}

// Another environment's episode e is its BatchEnv seeded EnvSeed(seed, 0, e),
// stepped with the constant action to its end.
TEST(ScriptedRollouts, PendulumEpisodesAreItsOwnEnvironmentsFlownToTheEnd) {
  ScriptedRolloutOptions o;
  o.env.name = "pendulum";
  o.action = 0.5f;
  o.episodes = 12;
  o.seed = 3;
  o.threads = 3;
  const std::vector<EpisodeRecord> records = *RunScriptedEpisodes(o);
  for (int64_t e = 0; e < o.episodes; ++e) {
    PendulumVecEnv one = *PendulumVecEnv::Create({}, 1, o.seed, 0, e);
    double sum = 0;
    for (int t = 0; t < 200; ++t) {
      one.Step(&o.action);
      sum += one.rewards()[0];
    }
    EXPECT_EQ(records[e].outcome, Outcome::kTimeout);
    EXPECT_EQ(records[e].length, 200);
    EXPECT_NEAR(records[e].episode_return, sum, 1e-6 * std::abs(sum)) << e;
  }
  o.policy = ScriptedPolicy::kRandom;
  const std::vector<EpisodeRecord> random = *RunScriptedEpisodes(o);
  o.threads = 1;
  EXPECT_EQ(RunScriptedEpisodes(o)->back().episode_return, random.back().episode_return);
}

TEST(ScriptedRollouts, RefusesBadOptions) {
  ScriptedRolloutOptions o;
  o.action = 1.5f;
  EXPECT_EQ(RunScriptedEpisodes(o).status().code(), absl::StatusCode::kInvalidArgument);
  o = ScriptedRolloutOptions{};
  o.episodes = 0;
  EXPECT_FALSE(RunScriptedEpisodes(o).ok());
}

TEST(VecEnv, EqualsIndependentRadarEnvsStepForStep) {
  constexpr int64_t kEnvs = 37;  // not a multiple of any vector width
  constexpr uint64_t kRunSeed = 2024, kActor = 3, kFirst = 10;
  RadarEnvOptions options;
  options.detection_scale = 4.0f;
  VecEnv vec = *VecEnv::Create(options, kEnvs, kRunSeed, kActor, kFirst);
  std::vector<RadarEnv> envs;
  std::vector<double> returns(kEnvs, 0.0);
  for (int64_t i = 0; i < kEnvs; ++i) {
    envs.push_back(MakeEnv(options, EnvSeed(kRunSeed, kActor, kFirst + i)));
    const Observation first = envs.back().Reset();
    for (int k = 0; k < kRadarObservationSize; ++k) {
      ASSERT_EQ(vec.observations()[i * kRadarObservationSize + k], first[k]);
    }
  }
  common::Random policy(1);
  std::vector<float> actions(kEnvs);
  int64_t episodes = 0;
  for (int step = 0; step < 1200; ++step) {  // beyond the time limit: every kind of ending
    for (float& a : actions) a = policy.Uniform(-1.2f, 1.2f);
    vec.Step(actions.data());
    int64_t ended = 0;
    for (int64_t i = 0; i < kEnvs; ++i) {
      const StepResult r = envs[i].Step(actions[i]);
      returns[i] += r.reward;
      ASSERT_EQ(vec.rewards()[i], r.reward) << "step " << step << " env " << i;
      ASSERT_EQ(vec.outcomes()[i], r.outcome);
      ASSERT_EQ(vec.terminated()[i], r.terminated());
      ASSERT_EQ(vec.truncated()[i], r.truncated());
      const float* obs = r.done() ? vec.final_observations() : vec.observations();
      for (int k = 0; k < kRadarObservationSize; ++k) ASSERT_EQ(obs[i * kRadarObservationSize + k], r.observation[k]);
      if (r.done()) {
        ++ended;
        ASSERT_EQ(vec.final_returns()[i], returns[i]);
        ASSERT_EQ(vec.final_lengths()[i], envs[i].steps());
        returns[i] = 0.0;
        const Observation next = envs[i].Reset();
        for (int k = 0; k < kRadarObservationSize; ++k) {
          ASSERT_EQ(vec.observations()[i * kRadarObservationSize + k], next[k]);
        }
      }
    }
    ASSERT_EQ(vec.episodes_ended(), ended);
    episodes += ended;
  }
  EXPECT_GT(episodes, kEnvs);
}

TEST(VecEnv, DetectionScaleReachesEveryEnvironment) {
  RadarEnvOptions options;
  options.start_heading = 0.0f;
  VecEnv vec = *VecEnv::Create(options, 16, 1);
  ASSERT_TRUE(vec.SetParameters({{"detection_scale", 1e30f}}).ok());
  const std::vector<float> actions(16, 0.0f);
  vec.Step(actions.data());
  EXPECT_EQ(vec.episodes_ended(), 16);
  for (int i = 0; i < 16; ++i) EXPECT_EQ(vec.outcomes()[i], Outcome::kDetected);
}

TEST(VecEnv, RefusesUnknownOrOutOfRangeParametersAndKeepsItsOwn) {
  RadarEnvOptions options;
  options.start_heading = 0.0f;
  VecEnv vec = *VecEnv::Create(options, 4, 1);
  for (const EnvParameters& bad : std::vector<EnvParameters>{{{"detection_scale", 1e30f}, {"wind", 3.0f}},
                                                             {{"detection_scale", 0.0f}},
                                                             {{"detection_scale", -1.0f}},
                                                             {{"detection_scale", INFINITY}},
                                                             {{"detection_scale", NAN}}}) {
    const absl::Status s = vec.SetParameters(bad);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << EnvParametersText(bad);
    EXPECT_EQ(s.code(), vec.CheckParameters(bad).code());
  }
  EXPECT_NE(vec.SetParameters({{"wind", 3.0f}}).message().find("no parameter 'wind'"), std::string::npos);
  // Still ENV.md's default scale 9: the first step from (45, 0) is far from detected.
  const std::vector<float> actions(4, 0.0f);
  vec.Step(actions.data());
  EXPECT_EQ(vec.episodes_ended(), 0);
}

// Gymnasium's Pendulum-v1, written here from its documentation, against
// PendulumVecEnv: observations, rewards, truncations and resets step for
// step over 8 environments x 1,000 random actions (five episodes each).
TEST(Pendulum, EqualsGymnasiumsEquationsStepForStep) {
  struct Reference {
    double th = 0, thdot = 0;
    int t = 0;
    common::Random rng;
    explicit Reference(uint64_t seed) : rng(seed) { Reset(); }
    void Reset() {
      th = -M_PI + 2 * M_PI * rng.Uniform();
      thdot = -1.0 + 2.0 * rng.Uniform();
      t = 0;
    }
    // Returns the reward; true in *truncated after 200 steps.
    double Step(double action, bool* truncated) {
      const double g = 10, m = 1, l = 1, dt = 0.05;
      const double u = std::clamp(action, -1.0, 1.0) * 2.0;
      const double norm = std::fmod(std::fmod(th + M_PI, 2 * M_PI) + 2 * M_PI, 2 * M_PI) - M_PI;
      const double cost = norm * norm + 0.1 * thdot * thdot + 0.001 * u * u;
      thdot = std::clamp(thdot + (3 * g / (2 * l) * std::sin(th) + 3.0 / (m * l * l) * u) * dt, -8.0, 8.0);
      th = th + thdot * dt;
      *truncated = ++t >= 200;
      return -cost;
    }
  };
  constexpr int kEnvs = 8;
  PendulumVecEnv env = *PendulumVecEnv::Create(PendulumOptions{}, kEnvs, 11, 2, 3);
  EXPECT_EQ(env.spec(), (EnvSpec{"pendulum", 3, 1}));
  std::vector<Reference> ref;
  for (int i = 0; i < kEnvs; ++i) ref.emplace_back(EnvSeed(11, 2, 3 + i));
  common::Random actions_rng(99);
  int truncations = 0;
  double worst = 0;
  for (int step = 0; step < 1000; ++step) {
    for (int i = 0; i < kEnvs; ++i) {
      const float* o = env.observations() + 3 * i;
      worst = std::max({worst, std::fabs(o[0] - std::cos(ref[i].th)), std::fabs(o[1] - std::sin(ref[i].th)),
                        std::fabs(o[2] - ref[i].thdot)});
    }
    std::vector<float> a(kEnvs);
    for (float& x : a) x = actions_rng.Uniform(-1.3f, 1.3f);  // beyond [-1, 1] too: clipped
    env.Step(a.data());
    for (int i = 0; i < kEnvs; ++i) {
      bool truncated = false;
      const double r = ref[i].Step(a[i], &truncated);
      EXPECT_NEAR(env.rewards()[i], r, 1e-5 * std::max(1.0, std::fabs(r))) << "step " << step << " env " << i;
      EXPECT_EQ(env.terminated()[i], 0);
      EXPECT_EQ(env.outcomes()[i], truncated ? Outcome::kTimeout : Outcome::kRunning);
      if (truncated) {
        ++truncations;
        const float* f = env.final_observations() + 3 * i;
        EXPECT_NEAR(f[0], std::cos(ref[i].th), 1e-5);
        EXPECT_NEAR(f[2], ref[i].thdot, 1e-5);
        EXPECT_EQ(env.final_lengths()[i], 200);
        ref[i].Reset();
      }
    }
  }
  EXPECT_LT(worst, 1e-5);
  EXPECT_EQ(truncations, kEnvs * 5);
  EXPECT_FALSE(env.SetParameters({{"detection_scale", 4.0f}}).ok());
  PendulumOptions bad;
  bad.dt = 0;
  EXPECT_NE(PendulumVecEnv::Create(bad, 1, 1).status().message().find("dt"), std::string::npos);
}

// A spec file's environment: its sizes and bounds, hand-computed returns
// (1 to time_limit steps), the JSON round trip, and each bad file refused
// naming the file and the key; no BatchEnv of it can be made here.
TEST(EnvSpecFile, GivesItsSizesAndBoundsAndRefusesBadFilesNamingTheKey) {
  const std::string dir = ::testing::TempDir();
  const auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + name) << text;
    return dir + name;
  };
  const std::string good =
      write("good.json", R"({"name": "mass", "observation_size": 2, "action_size": 1, )"
                         R"("max_abs_observation": 5, "time_limit": 100, "min_reward": -25.4, "max_reward": 0.5})");
  const EnvOptions o = *ReadEnvSpecFile(good);
  EXPECT_EQ(o.name, "mass");
  EXPECT_TRUE(IsExternal(o));
  EXPECT_FALSE(IsRadar(o));
  EXPECT_EQ(*SpecOf(o), (EnvSpec{"mass", 2, 1}));
  EXPECT_TRUE(ValidateEnvOptions(o).ok());
  const OutputBounds b = *OutputBoundsOf(o);
  EXPECT_EQ(b.min_reward, -25.4);
  EXPECT_EQ(b.max_reward, 0.5);
  EXPECT_NEAR(b.min_return, -2540.0, 1e-9);  // 100 steps of the least reward
  EXPECT_NEAR(b.max_return, 50.0, 1e-12);
  EXPECT_EQ(b.max_abs_observation, 5.0);
  EXPECT_EQ(b.time_limit, 100);
  EXPECT_EQ(*ExternalEnvFromJson(ExternalEnvToJson(*o.external)), *o.external);
  EXPECT_EQ(MakeBatchEnv(o, 1, 1).status().message(),
            "env mass comes from a spec file: only actors that bring it (python3 -m desac.actor) can step it");

  // Without reward bounds: any finite reward, returns unbounded.
  ExternalEnv open = *o.external;
  open.min_reward.reset();
  open.max_reward.reset();
  EXPECT_TRUE(std::isinf(open.Bounds().min_return) && open.Bounds().min_return < 0);
  EXPECT_TRUE(std::isinf(open.Bounds().max_reward) && open.Bounds().max_reward > 0);
  EXPECT_FALSE(ExternalEnvToJson(open).contains("min_reward"));
  // Positive least reward and negative greatest: one step bounds the return.
  open.min_reward = 1.0;
  open.max_reward = 2.0;
  EXPECT_EQ(open.Bounds().min_return, 1.0);
  EXPECT_EQ(open.Bounds().max_return, 200.0);

  const std::pair<const char*, const char*> bad[] = {
      {R"({"name": "mass", "observation_size": 2})", "env spec: 'action_size' is missing (an integer in [0, 2^30])"},
      {R"({"name": "mass", "observation_size": 2.5})",
       "env spec: 'observation_size' must be an integer in [0, 2^30], got 2.5"},
      {R"({"name": "mass", "observation_size": 2, "action_size": 1, "time_limit": 9})",
       "env spec: 'max_abs_observation' is missing (a number)"},
      {R"({"name": 7})", "env spec: 'name' must be a string, got 7"},
      {R"({"name": "mass", "observation_size": 2, "action_size": 1, "max_abs_observation": 5, "time_limit": 0})",
       "env spec 'mass': time_limit must be >= 1, got 0"},
      {R"({"name": "pendulum", "observation_size": 3, "action_size": 1, "max_abs_observation": 8, "time_limit": 1})",
       "env spec name 'pendulum' is a built-in environment's: use --env pendulum"},
      {R"({"name": "mass", "observation_size": 0, "action_size": 1, "max_abs_observation": 5, "time_limit": 9})",
       "observation size 0 and action size 1 must be in [1, 4096]"},
      {R"({"name": "mass", "observation_size": 2, "action_size": 1, "max_abs_observation": -1, "time_limit": 9})",
       "max_abs_observation must be finite and > 0, got -1"},
      {R"({"name": "mass", "observation_size": 2, "action_size": 1, "max_abs_observation": 1, "time_limit": 9,)"
       R"( "min_reward": 1, "max_reward": 0})",
       "min_reward 1 is above max_reward 0"},
      {R"({"name": "mass", "size": 2})", "unknown key 'size'"},
      {"[1, 2]", "env spec must be a JSON object"},
      {"{not json", "not valid JSON"},
  };
  for (const auto& [text, message] : bad) {
    const std::string path = write("bad.json", text);
    const absl::Status s = ReadEnvSpecFile(path).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_NE(s.message().find("env spec file '" + path + "': "), std::string::npos) << s;
    EXPECT_NE(s.message().find(message), std::string::npos) << s;
  }
  EXPECT_EQ(ReadEnvSpecFile(dir + "none.json").status().message(),
            "env spec file '" + dir + "none.json': cannot be read");
}

TEST(Registry, FindsTheRadarAndRefusesUnknownNames) {
  const absl::StatusOr<EnvSpec> radar = FindEnvSpec("radar");
  ASSERT_TRUE(radar.ok());
  EXPECT_EQ(*radar, (EnvSpec{"radar", 5, 1}));
  EXPECT_EQ(EnvNames(), (std::vector<std::string>{"radar", "pendulum"}));
  EXPECT_EQ(*FindEnvSpec("pendulum"), (EnvSpec{"pendulum", 3, 1}));
  const absl::Status unknown = FindEnvSpec("cartpole").status();
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.message().find("unknown environment 'cartpole' (known: radar, pendulum)"), std::string::npos)
      << unknown;
  EnvOptions options;
  options.radar.detection_scale = 4.0f;
  std::unique_ptr<BatchEnv> made = *MakeBatchEnv(options, 3, 2024, 1, 5);
  EXPECT_EQ(made->spec(), *radar);
  EXPECT_EQ(made->size(), 3);
  // The same streams as a VecEnv of those seeds.
  VecEnv direct = *VecEnv::Create(options.radar, 3, 2024, 1, 5);
  EXPECT_TRUE(std::equal(direct.observations(), direct.observations() + 15, made->observations()));
  EXPECT_TRUE(ValidateEnvOptions(options).ok());
  options.radar.speed = -1.0f;
  EXPECT_EQ(ValidateEnvOptions(options).code(), absl::StatusCode::kInvalidArgument);
  options.radar.speed = RadarEnvOptions{}.speed;
  options.name = "cartpole";
  EXPECT_EQ(ValidateEnvOptions(options).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeBatchEnv(options, 3, 1).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace desac::env
