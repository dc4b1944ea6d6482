// The learning-curve endpoint: per-seed window means, hand-computed; the
// tests against an independent count of splits; malformed files refused
// naming the run and the key.
#include "eval/learning_curves.h"

#include <cmath>
#include <string>

#include "gtest/gtest.h"

namespace desac::eval {
namespace {

// A run whose deterministic detection at update u is values[u / 1000 - 1]
// (updates 1000, 2000, ...); stochastic detection is 1 - that.
nlohmann::json RunJson(const std::string& arm, int seed, const std::vector<double>& values) {
  nlohmann::json checkpoints = nlohmann::json::array();
  for (size_t k = 0; k < values.size(); ++k) {
    checkpoints.push_back({{"update", 1000 * static_cast<int64_t>(k + 1)},
                           {"deterministic", {{"detection_probability", values[k]}, {"return_mean", 10.0 * k}}},
                           {"stochastic", {{"detection_probability", 1.0 - values[k]}, {"return_mean", 0.0}}}});
  }
  return {{"arm", arm}, {"seed", seed}, {"provenance", nlohmann::json::array()}, {"checkpoints", checkpoints}};
}

std::vector<CurveRun> Parse(const nlohmann::json& file) {
  absl::StatusOr<std::vector<CurveRun>> runs = ParseCurves(file, "curves.json");
  EXPECT_TRUE(runs.ok()) << runs.status();
  return runs.ok() ? *runs : std::vector<CurveRun>{};
}

TEST(LearningCurves, ASeedsValueIsItsMeanOverTheWindowOnly) {
  // Window 2000-3000: the second and third checkpoints.
  const nlohmann::json file = {RunJson("desac", 2, {9, 0.2, 0.4, 9}), RunJson("desac", 1, {9, 0.1, 0.3, 9}),
                               RunJson("sac", 1, {9, 0.0, 0.0, 9}), RunJson("sac", 2, {9, 0.1, 0.1, 9})};
  EndpointOptions o;
  o.from = 2000;
  o.to = 3000;
  absl::StatusOr<EndpointReport> r = Endpoint(Parse(file), o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->window_updates, (std::vector<int64_t>{2000, 3000}));
  ASSERT_EQ(r->arms.size(), 2u);
  EXPECT_EQ(r->arms[0].arm, "desac");
  EXPECT_EQ(r->arms[0].seeds, (std::vector<int64_t>{1, 2}));  // ordered by seed, values alongside
  EXPECT_NEAR(r->arms[0].values[0], 0.2, 1e-12);
  EXPECT_NEAR(r->arms[0].values[1], 0.3, 1e-12);
  EXPECT_NEAR(r->arms[0].mean, 0.25, 1e-12);
  EXPECT_NEAR(r->arms[0].sd, std::sqrt(0.005), 1e-12);  // (0.05^2 * 2) / (2 - 1)
  EXPECT_NEAR(r->arms[1].mean, 0.05, 1e-12);
  ASSERT_EQ(r->comparisons.size(), 1u);
  EXPECT_NEAR(r->comparisons[0].permutation.estimate, 0.2, 1e-12);
  // 2 against 2: 6 splits, the observed one and its mirror as extreme: p = 2/6.
  EXPECT_EQ(r->comparisons[0].permutation.splits, 6);
  EXPECT_NEAR(r->comparisons[0].permutation.p_value, 2.0 / 6.0, 1e-12);
  EXPECT_NEAR(r->comparisons[0].holm_p, 2.0 / 6.0, 1e-12);  // one comparison: unadjusted
  EXPECT_NE(r->comparisons[0].verdict.find("inconclusive at 2 against 2 seeds"), std::string::npos);
  // The stochastic policy is 1 - the deterministic value here.
  o.policy = "stochastic";
  absl::StatusOr<EndpointReport> s = Endpoint(Parse(file), o);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NEAR(s->arms[0].mean, 0.75, 1e-12);
  EXPECT_NEAR(s->comparisons[0].permutation.estimate, -0.2, 1e-12);
}

TEST(LearningCurves, TenAgainstTenCountEverySplitAndHolmAdjustsTwo) {
  // Every desac seed above every sac seed: only the observed split and its
  // mirror are as extreme, p = 2 / C(20, 10) = 2 / 184,756. sac1 equals
  // desac but for one seed's tie-free shift: a p near 1.
  nlohmann::json file = nlohmann::json::array();
  for (int seed = 0; seed < 10; ++seed) {
    file.push_back(RunJson("desac", seed, {0.5 + 0.01 * seed}));
    file.push_back(RunJson("sac", seed, {0.1 + 0.01 * seed}));
    file.push_back(RunJson("sac1", seed, {0.5 + 0.01 * seed + (seed == 0 ? 0.001 : 0.0)}));
  }
  EndpointOptions o;
  o.from = 0;
  o.to = 1000;
  absl::StatusOr<EndpointReport> r = Endpoint(Parse(file), o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->comparisons.size(), 2u);
  const SeedComparison& sac = r->comparisons[0];
  EXPECT_EQ(sac.arm, "sac");
  EXPECT_TRUE(sac.permutation.exact);
  EXPECT_EQ(sac.permutation.splits, 184'756);
  EXPECT_NEAR(sac.permutation.p_value, 2.0 / 184'756, 1e-15);
  EXPECT_NEAR(sac.holm_p, 2 * 2.0 / 184'756, 1e-15);  // the smaller of two, times two
  EXPECT_NE(sac.verdict.find("desac higher than sac"), std::string::npos) << sac.verdict;
  const SeedComparison& sac1 = r->comparisons[1];
  EXPECT_GT(sac1.permutation.p_value, 0.9);
  EXPECT_GE(sac1.holm_p, sac1.permutation.p_value);
  // Both arms' sd is that of 0.5, 0.51, ..., 0.59: sqrt(sum (k - 4.5)^2 / 9) / 100 = 0.0302765.
  const double sd = std::sqrt(82.5 / 9.0) / 100.0;
  EXPECT_NEAR(r->arms[0].sd, sd, 1e-12);
  // (z(1 - 0.025/2) + z(0.8)) * sqrt(2 sd^2 / 10), and at 0.05: (1.959964 + 0.841621).
  EXPECT_NEAR(sac.mdd_first_step, (2.241403 + 0.841621) * sd * std::sqrt(0.2), 1e-6);
  EXPECT_NEAR(sac.mdd_alpha, (1.959964 + 0.841621) * sd * std::sqrt(0.2), 1e-6);
}

TEST(LearningCurves, WhatCannotBeComparedIsRefusedNamingTheRun) {
  EndpointOptions o;
  o.from = 1000;
  o.to = 2000;
  // A run missing a checkpoint of the window that another has.
  absl::StatusOr<EndpointReport> r =
      Endpoint(Parse({RunJson("desac", 1, {0.1, 0.2}), RunJson("desac", 2, {0.1}), RunJson("sac", 1, {0.1, 0.2})}), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("desac seed 2 has 1 checkpoints"), std::string::npos) << r.status();
  // One seed cannot have a spread.
  r = Endpoint(Parse({RunJson("desac", 1, {0.1, 0.2}), RunJson("desac", 2, {0.1, 0.2}), RunJson("sac", 1, {0.1, 0.2})}),
               o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("arm 'sac' has 1 seed"), std::string::npos) << r.status();
  // No such arm.
  o.against = "ppo";
  r = Endpoint(Parse({RunJson("desac", 1, {0.1}), RunJson("desac", 2, {0.1})}), o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  // No such measure.
  o.against = "desac";
  o.measure = "closest";
  r = Endpoint(Parse({RunJson("desac", 1, {0.1}), RunJson("desac", 2, {0.1})}), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("desac seed 1 has no deterministic closest at update 1000"), std::string::npos)
      << r.status();
}

TEST(LearningCurves, MalformedFilesAreOneLineNamingTheRunAndKey) {
  const auto error = [](const nlohmann::json& file) {
    absl::StatusOr<std::vector<CurveRun>> runs = ParseCurves(file, "curves.json");
    return runs.ok() ? std::string("accepted") : std::string(runs.status().message());
  };
  EXPECT_EQ(error(nlohmann::json::object()), "curves.json: top level: not a list of runs");
  EXPECT_EQ(error(nlohmann::json::array({{{"arm", "desac"}, {"seed", 1.5}, {"checkpoints", nlohmann::json::array()}}})),
            "curves.json: run 0: needs a string \"arm\", a whole \"seed\" and a list \"checkpoints\"");
  EXPECT_EQ(error({RunJson("desac", 1, {0.1}), RunJson("desac", 1, {0.2})}), "curves.json: desac seed 1: listed twice");
  nlohmann::json bad = RunJson("sac", 3, {0.1});
  bad["checkpoints"][0]["stochastic"]["return_mean"] = "high";
  EXPECT_EQ(error(nlohmann::json::array({bad})),
            "curves.json: sac seed 3 update 1000: stochastic return_mean is not a number");
  nlohmann::json twice = RunJson("sac", 3, {0.1, 0.2});
  twice["checkpoints"][1]["update"] = 1000;
  EXPECT_EQ(error(nlohmann::json::array({twice})), "curves.json: sac seed 3: update 1000 listed twice");
  EXPECT_EQ(ReadCurves("/nonexistent/curves.json").status().code(), absl::StatusCode::kNotFound);
}

TEST(LearningCurves, MeanCurvesAverageEachArmsSeedsAtEachUpdate) {
  absl::StatusOr<CurveMeans> m = MeanCurves(
      Parse({RunJson("desac", 1, {0.1, 0.3}), RunJson("desac", 2, {0.3, 0.5}), RunJson("sac", 1, {0.0, 1.0})}),
      "deterministic", "detection_probability");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->arms, (std::vector<std::string>{"desac", "sac"}));
  EXPECT_EQ(m->updates, (std::vector<int64_t>{1000, 2000}));
  EXPECT_NEAR(m->means[0][0], 0.2, 1e-12);
  EXPECT_NEAR(m->means[0][1], 0.4, 1e-12);
  EXPECT_NEAR(m->means[1][1], 1.0, 1e-12);
}

}  // namespace
}  // namespace desac::eval
