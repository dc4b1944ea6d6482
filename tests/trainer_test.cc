#include "job/trainer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <set>
#include <string>
#include <thread>
#include <tuple>

#include "absl/synchronization/notification.h"
#include "common/stats.h"
#include "fmt/format.h"
#include "gtest/gtest.h"
#include "job/dashboard_figures.h"
#include "job/run_counters.h"
#include "job/run_state.h"
#include "nlohmann/json.hpp"
#include "tests/support/read_file.h"

namespace desac::job {
namespace {

using learner::Learner;
using learner::LearnerOptions;

// A run small enough for a unit test: 120 updates of a tiny DESAC.
TrainOptions Tiny() {
  TrainOptions o = *PresetOptions("fast");
  o.learner.batch_size = 32;
  o.learner.quantiles = o.learner.target_quantiles = 8;
  o.learner.network.hidden = 16;
  o.updates = 120;
  o.warmup_steps = 300;
  o.min_replay_size = 300;
  o.log_every = 40;
  o.checkpoint_every = 60;
  o.envs_per_actor = 8;
  o.eval_episodes = 30;
  o.eval_threads = 2;
  o.curriculum = "1@0,9@80";
  return o;
}

std::vector<nlohmann::json> ReadLines(const std::string& path) {
  std::vector<nlohmann::json> rows;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) rows.push_back(nlohmann::json::parse(line));
  return rows;
}

TEST(TrainOptions, PresetsAndJson) {
  const TrainOptions paper = *PresetOptions("paper");
  EXPECT_EQ(paper.curriculum, "1@0,4@200000,9@400000");
  EXPECT_EQ(paper.updates, 1'000'000);
  EXPECT_EQ(paper.learner.actor_lr, 2e-5);
  EXPECT_EQ(paper.replay_capacity, 150'000);
  EXPECT_EQ(paper.warmup_steps, 5'000);
  // Table 2 and docs/ALGORITHM.md's defaults.
  EXPECT_EQ(paper.learner.critic_lr, 1e-4);
  EXPECT_EQ(paper.learner.alpha_lr, 1e-5);
  EXPECT_EQ(paper.learner.tau, 0.005);
  EXPECT_EQ(paper.learner.quantiles, 32);
  EXPECT_EQ(paper.learner.network.critics, 2);
  EXPECT_EQ(paper.learner.batch_size, 256);
  // Every preset's intrinsic weights are the documented defaults: the paper
  // preset once ran DESAC at w_e = 1e-3, w_a = -1e-3, where it loiters.
  for (const char* preset : {"paper", "fast", "fast-paper-lr"}) {
    const TrainOptions p = *PresetOptions(preset);
    EXPECT_EQ(p.learner.epistemic_weight, 1e-4) << preset;
    EXPECT_EQ(p.learner.aleatoric_weight, -1e-5) << preset;
  }
  EXPECT_EQ(PresetOptions("slow").status().code(), absl::StatusCode::kInvalidArgument);
  // fast-paper-lr: the fast preset's budget and curriculum with Table 2's rates and tau.
  const TrainOptions fast = *PresetOptions("fast"), slow_lr = *PresetOptions("fast-paper-lr");
  EXPECT_EQ(slow_lr.updates, fast.updates);
  EXPECT_EQ(slow_lr.curriculum, fast.curriculum);
  EXPECT_EQ(slow_lr.learner.quantiles, fast.learner.quantiles);
  EXPECT_EQ(slow_lr.learner.actor_lr, 2e-5);
  EXPECT_EQ(slow_lr.learner.critic_lr, 1e-4);
  EXPECT_EQ(slow_lr.learner.alpha_lr, 1e-5);
  EXPECT_EQ(slow_lr.learner.tau, 0.005);
  EXPECT_EQ(fast.learner.critic_lr, 1e-3);
  TrainOptions o = Tiny();
  TrainOptions back = *PresetOptions("paper");
  ASSERT_TRUE(FromJson(nlohmann::json(o), &back).ok());
  EXPECT_EQ(nlohmann::json(back), nlohmann::json(o));
  EXPECT_NE(FromJson(nlohmann::json{{"update", 5}}, &back).message().find("unknown train option 'update'"),
            std::string::npos);
  EXPECT_FALSE(FromJson(nlohmann::json{{"curriculum", "9@5"}}, &back).ok());
}

TEST(TrainOptions, EnvironmentKnobsAndWholeNumbersInJson) {
  TrainOptions o = *PresetOptions("fast");
  ASSERT_TRUE(
      FromJson(nlohmann::json{{"time_limit", 160}, {"max_turn", 0.05}, {"observe_radar_distance", false}}, &o).ok());
  EXPECT_EQ(o.env.radar.time_limit, 160);
  EXPECT_EQ(o.env.radar.max_turn, 0.05f);
  EXPECT_FALSE(o.env.radar.observe_radar_distance);
  EXPECT_EQ(
      EnvJson(o.env),
      (nlohmann::json{{"env", "radar"}, {"time_limit", 160}, {"max_turn", 0.05f}, {"observe_radar_distance", false}}));
  // Defaults: ENV.md's.
  EXPECT_EQ(EnvJson(TrainOptions().env), (nlohmann::json{{"env", "radar"},
                                                         {"time_limit", 500},
                                                         {"max_turn", 0.10471975511965977f},
                                                         {"observe_radar_distance", true}}));
  // A fraction for a whole-number option is refused, naming it; 256.0 is 256.
  ASSERT_TRUE(FromJson(nlohmann::json{{"learner", {{"batch_size", 128.0}}}}, &o).ok());
  EXPECT_EQ(o.learner.batch_size, 128);
  for (const auto& [j, name] : {std::pair{nlohmann::json{{"updates", 1.5}}, "updates"},
                                {nlohmann::json{{"learner", {{"batch_size", 256.7}}}}, "batch_size"},
                                {nlohmann::json{{"time_limit", -3.0e30}}, "time_limit"},
                                {nlohmann::json{{"learner", {{"seed", -1}}}}, "seed"},
                                {nlohmann::json{{"eval_threads", 3e9}}, "eval_threads"},
                                {nlohmann::json{{"observe_radar_distance", 1}}, "observe_radar_distance"},
                                {nlohmann::json{{"max_turn", "fast"}}, "max_turn"}}) {
    TrainOptions t = *PresetOptions("fast");
    const absl::Status st = FromJson(j, &t);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << j;
    EXPECT_NE(st.message().find(std::string("option ") + name + " must be"), std::string::npos) << st;
  }
  // Out-of-range knobs are refused by the environment's own check.
  EXPECT_NE(FromJson(nlohmann::json{{"max_turn", 4.0}}, &o).message().find("max_turn"), std::string::npos);
  // A whole number beyond what the field holds is out of the option's range
  // (its own, not the int32 that holds it); a fraction is a fraction.
  for (const auto& [j, message] :
       {std::pair{nlohmann::json{{"time_limit", -3.0e30}},
                  "train option time_limit must be >= 1 and <= 1e+06, got -3e+30"},
        {nlohmann::json{{"time_limit", 3000000000LL}},
         "train option time_limit must be >= 1 and <= 1e+06, got 3000000000"},
        {nlohmann::json{{"updates", 1e20}}, "train option updates must be >= 1 and <= 1e+09, got 1e+20"},
        {nlohmann::json{{"updates", 1.5}}, "train option updates must be a whole number, got 1.5"}}) {
    TrainOptions t = *PresetOptions("fast");
    EXPECT_EQ(FromJson(j, &t).message(), message) << j;
  }
}

// The run state round-trips, and every malformed one is an InvalidArgument
// naming the checkpoint and the key, never an exception.
// Pendulum-v1's preset: its sizes, its bounds (hand-computed from Gymnasium's
// constants), no curriculum, and the radar's options refused.
TEST(TrainOptions, PendulumPresetTrainsThePendulumAndRefusesTheRadarsOptions) {
  const TrainOptions p = *PresetOptions("pendulum");
  ASSERT_TRUE(p.Validate().ok()) << p.Validate();
  EXPECT_EQ(p.Spec(), (EnvSpec{"pendulum", 3, 1}));
  EXPECT_EQ(p.ReplayOptions().spec, p.Spec());
  EXPECT_EQ(p.learner.network.observation_size, 3);
  EXPECT_EQ(p.curriculum, "none");
  const auto named = [](const char* name) {
    env::EnvOptions e;
    e.name = name;
    return e;
  };
  EXPECT_EQ(*DefaultPreset(named("pendulum")), "pendulum");
  EXPECT_EQ(*DefaultPreset(named("radar")), "fast");
  EXPECT_FALSE(DefaultPreset(named("cartpole")).ok());

  const double worst = -(M_PI * M_PI + 0.1 * 8 * 8 + 0.001 * 2 * 2);  // -16.2736...
  const env::OutputBounds b = p.Bounds();
  EXPECT_NEAR(b.min_reward, worst, 1e-12);
  EXPECT_EQ(b.max_reward, 0.0);
  EXPECT_NEAR(b.min_return, 200 * worst, 1e-9);
  EXPECT_EQ(b.max_abs_observation, 8.0);
  EXPECT_EQ(b.time_limit, 200);
  const replay::TransitionBounds t = TransitionBoundsFor(b);
  // The bounds themselves: the validator adds its margin (ReplayBuffer.RefusesRewardsAndObservationsOutsideTheBounds).
  EXPECT_EQ(t.min_reward, static_cast<float>(worst));
  EXPECT_EQ(t.max_reward, 0.0f);
  EXPECT_EQ(t.max_abs_observation, 8.0f);
  EXPECT_EQ(EnvJson(p.env), (nlohmann::json{{"env", "pendulum"}}));

  TrainOptions o = p;
  o.curriculum = "1@0";
  EXPECT_EQ(o.Validate().message(),
            "train option curriculum is the radar's detection scale; env pendulum takes \"none\", got '1@0'");
  o = p;
  o.env.radar.observe_radar_distance = false;
  EXPECT_EQ(o.Validate().message(), "train option observe_radar_distance is the radar's; env pendulum has none");
  TrainOptions radar = *PresetOptions("fast");
  radar.curriculum = "none";
  EXPECT_FALSE(radar.Validate().ok());
  // JSON: the env key round-trips; an unknown one is refused naming the known.
  TrainOptions back = *PresetOptions("pendulum");
  ASSERT_TRUE(FromJson(nlohmann::json(p), &back).ok());
  EXPECT_EQ(nlohmann::json(back), nlohmann::json(p));
  EXPECT_EQ(FromJson(nlohmann::json{{"env", "cartpole"}}, &back).message(),
            "train option env must be one of radar, pendulum, got \"cartpole\"");
  // The radar's preset with env pendulum: the networks follow, the radar's curriculum is refused.
  TrainOptions fast = *PresetOptions("fast");
  EXPECT_NE(FromJson(nlohmann::json{{"env", "pendulum"}}, &fast).message().find("curriculum is the radar's"),
            std::string::npos);
  EXPECT_EQ(fast.learner.network.observation_size, 3);
}

// An environment from a spec file: the sb3 preset by default (SB3's SAC
// defaults, target entropy -(action size)), networks and replay sized by it,
// its spec kept in the JSON (a resumed run needs no file), radar presets and
// the pendulum's refused naming it.
TEST(TrainOptions, AnEnvironmentFromASpecFileTrainsWithTheSb3PresetAndKeepsItsSpecInJson) {
  env::EnvOptions e;
  e.name = "arm";
  e.external = env::ExternalEnv{{"arm", 7, 3}, 10.0, 50, -1.0, 1.0};
  ASSERT_EQ(*DefaultPreset(e), "sb3");
  const TrainOptions o = *PresetOptionsFor("", e);
  ASSERT_TRUE(o.Validate().ok()) << o.Validate();
  EXPECT_EQ(o.preset, "sb3");
  EXPECT_EQ(o.Spec(), (EnvSpec{"arm", 7, 3}));
  EXPECT_EQ(o.ReplayOptions().spec, o.Spec());
  EXPECT_EQ((std::pair{o.learner.network.observation_size, o.learner.network.action_size}), (std::pair{7, 3}));
  EXPECT_EQ(o.learner.target_entropy, -3.0);
  EXPECT_EQ((std::tuple{o.learner.actor_lr, o.learner.critic_lr, o.learner.gamma, o.learner.tau}),
            (std::tuple{3e-4, 3e-4, 0.99, 0.005}));
  EXPECT_EQ(o.curriculum, "none");
  EXPECT_EQ(o.Bounds().min_return, -50.0);
  EXPECT_EQ(o.ReplayOptions().bounds.max_abs_observation, 10.0f);

  const nlohmann::json j = o;
  EXPECT_EQ(j["env"], "arm");
  EXPECT_EQ(j["env_spec"]["observation_size"], 7);
  EXPECT_EQ(EnvJson(o.env)["env_spec"], j["env_spec"]);
  TrainOptions back;  // the radar's defaults, as a resumed run starts
  ASSERT_TRUE(FromJson(j, &back).ok()) << FromJson(j, &back);
  EXPECT_EQ(nlohmann::json(back), j);
  EXPECT_EQ(back.env.external, o.env.external);
  // A config that names a built-in environment drops the spec.
  TrainOptions pendulum = back;
  nlohmann::json to_pendulum = nlohmann::json(*PresetOptions("pendulum"));
  ASSERT_TRUE(FromJson(to_pendulum, &pendulum).ok());
  EXPECT_FALSE(pendulum.env.external.has_value());
  EXPECT_EQ(pendulum.Spec(), (EnvSpec{"pendulum", 3, 1}));

  EXPECT_EQ(PresetOptionsFor("fast", e).status().message(), "preset fast trains env radar, not arm (its preset: sb3)");
  EXPECT_EQ(PresetOptionsFor("pendulum", e).status().message(),
            "preset pendulum trains env pendulum, not arm (its preset: sb3)");
  env::EnvOptions radar;
  EXPECT_EQ(PresetOptionsFor("sb3", radar).status().message(),
            "preset sb3 trains any environment but the radar, not radar (its preset: fast)");
  env::EnvOptions pendulum_env;
  pendulum_env.name = "pendulum";
  EXPECT_EQ(PresetOptionsFor("sb3", pendulum_env)->Spec(), (EnvSpec{"pendulum", 3, 1}));
}

TEST(RunState, RoundTripsAndRefusesWhatIsMalformed) {
  RunState s;
  s.options = Tiny();
  s.env_steps = 1234;
  s.episodes = 56;
  s.recent_episodes = {{101.3, 150, env::Outcome::kTarget, 9.5}, {2.0, 40, env::Outcome::kDetected, 3.0}};
  s.seconds = 12.5;
  PeriodicEval best;
  best.update = 700;
  s.best_eval = best;
  const std::string text = RunStateToJson(s);
  const nlohmann::json j = nlohmann::json::parse(text);
  EXPECT_EQ(j["format_version"], kRunStateVersion);
  const absl::StatusOr<RunState> back = RunStateFromJson(text, "c.pt");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(nlohmann::json(back->options), nlohmann::json(s.options));
  EXPECT_EQ(back->env_steps, 1234);
  EXPECT_EQ(back->episodes, 56);
  EXPECT_EQ(back->seconds, 12.5);
  ASSERT_EQ(back->recent_episodes.size(), 2u);
  EXPECT_EQ(back->recent_episodes[1].outcome, env::Outcome::kDetected);
  EXPECT_EQ(back->recent_episodes[1].length, 40);
  ASSERT_TRUE(back->best_eval.has_value());
  EXPECT_EQ(back->best_eval->update, 700);
  // A checkpoint of before the version and the window: version 1, empty window.
  nlohmann::json old = j;
  old.erase("format_version");
  old.erase("recent_episodes");
  EXPECT_TRUE(RunStateFromJson(old.dump(), "c.pt").ok());
  const auto with = [&](const char* key, const nlohmann::json& value) {
    nlohmann::json bad = j;
    if (value.is_null()) {
      bad.erase(key);
    } else {
      bad[key] = value;
    }
    return bad.dump();
  };
  for (const auto& [bad, says] : std::vector<std::pair<std::string, std::string>>{
           {"{not json", "is not a JSON object"},
           {with("format_version", 3), "format version 3, newer"},
           {with("env_steps", nullptr), "has no env_steps"},
           {with("env_steps", "many"), "env_steps must be a whole number"},
           {with("seconds", nlohmann::json::array()), "seconds must be a number"},
           {with("train_options", nullptr), "has no train_options"},
           {with("train_options", {{"updates", -5}}), "updates"},
           {with("recent_episodes", {{1.0, 2}}), "recent_episodes holds [1.0,2]"},
           {with("recent_episodes", {{1.0, 2, 9}}), "recent_episodes holds"},
           {with("best_eval", {{"update", "x"}}), "best_eval"}}) {
    const absl::StatusOr<RunState> r = RunStateFromJson(bad, "c.pt");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(r.status().message().find("checkpoint 'c.pt': its run state"), std::string::npos) << r.status();
    EXPECT_NE(r.status().message().find(says), std::string::npos) << r.status();
  }
}

// The in-process buffer samples only once the actor has filled the rate
// limiter's window, so the batches, and every row, do not depend on how the
// threads were scheduled: two runs of one seed agree in every value but the
// wall-clock ones, also when the second runs beside a load of its own.
TEST(Trainer, EmbeddedRunsOfOneSeedWriteTheSameRows) {
  TrainOptions o = Tiny();
  o.eval_episodes = 0;
  o.eval_every = 0;
  std::vector<std::vector<nlohmann::json>> runs;
  for (int run = 0; run < 2; ++run) {
    const std::string dir = ::testing::TempDir() + "trainer_test_same_rows" + std::to_string(run);
    std::filesystem::remove_all(dir);
    std::atomic<bool> busy{run == 1};
    std::thread load([&] {  // competes for the cores during the second run
      while (busy.load()) {
      }
    });
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, /*resume=*/false);
    ASSERT_TRUE(t->Run(nullptr).ok());
    busy.store(false);
    load.join();
    runs.push_back(ReadLines(dir + "/metrics.jsonl"));
    for (nlohmann::json& row : runs.back()) {
      for (const char* timing : {"seconds", "updates_per_second", "env_steps_per_second", "update_ms"}) {
        row.erase(timing);
      }
    }
  }
  ASSERT_EQ(runs[0].size(), 3u);
  EXPECT_EQ(runs[0], runs[1]);
}

TEST(Trainer, WritesMetricsCheckpointAndEvaluationThenResumes) {
  const std::string dir = ::testing::TempDir() + "trainer_test_run";
  std::filesystem::remove_all(dir);
  std::vector<TrainProgress> seen;
  TrainOptions o = Tiny();
  // The smallest drift allowed (one batch + one actor step of 8 inserts at 64
  // samples each), so the env-step count below has a tight band.
  o.error_buffer = 32 + 64 * 8;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, /*resume=*/false);
    ASSERT_TRUE(t->Run([&](const TrainProgress& p) { seen.push_back(p); }).ok());
  }
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen.back().updates, 120);
  EXPECT_EQ(seen[0].detection_scale, 1.0f);
  EXPECT_EQ(seen.back().detection_scale, 9.0f);
  EXPECT_EQ(seen.back().curriculum_stage, 1);
  // The rate limiter keeps 64 * inserted - sampled within error_buffer (544)
  // of 64 * min_replay_size (300): after 120 updates of 32 samples (3,840),
  // the 120th sample needed inserted >= (19,200 - 544 + 3,840) / 64 = 351.5,
  // and inserts stop at 300 + (544 + 3,840) / 64 = 368.5; the actor counts one
  // chunk of 8 before inserting it. That is 300 + 0.5 per update (32 / 64), +-8.
  EXPECT_GE(seen.back().env_steps, 352);
  EXPECT_LE(seen.back().env_steps, 368 + 8);
  const std::vector<nlohmann::json> rows = ReadLines(dir + "/metrics.jsonl");
  ASSERT_EQ(rows.size(), 3u);
  for (const char* key :
       {"update", "env_steps", "critic_loss", "actor_loss", "alpha", "epistemic_mean", "aleatoric_mean",
        "recent_return_mean", "recent_detection_rate", "detection_scale", "updates_per_second"}) {
    EXPECT_TRUE(rows[0].contains(key)) << key;
  }
  EXPECT_TRUE(std::filesystem::exists(dir + "/checkpoint.pt"));
  std::ifstream eval_file(dir + "/eval.json");
  const nlohmann::json eval = nlohmann::json::parse(eval_file);
  EXPECT_EQ(eval["episodes"], 30);
  EXPECT_EQ(eval["detection_scale"], 9.0);
  EXPECT_TRUE(eval["epistemic_mean"].is_number());

  // Resume with a larger budget: counters continue, metrics are appended.
  TrainOptions more = Tiny();
  {
    nlohmann::json extra = nlohmann::json::parse(*Learner::ReadExtra(dir + "/checkpoint.pt"));
    EXPECT_EQ(extra["train_options"]["updates"], 120);
  }
  std::unique_ptr<Trainer> resumed = *Trainer::Create(more, dir, /*resume=*/true);
  EXPECT_EQ(resumed->options().updates, 120);  // the run's own options win
  ASSERT_TRUE(resumed->Run(nullptr).ok());     // budget already spent: no new updates
  EXPECT_EQ(ReadLines(dir + "/metrics.jsonl").size(), 3u);
}

TEST(Trainer, KeepsEveryCheckpointAndRecordsWhatBuiltEachSession) {
  const std::string dir = ::testing::TempDir() + "trainer_test_kept";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.checkpoint_every = 40;
  o.eval_every = 0;
  o.keep_checkpoints = true;
  ASSERT_TRUE((*Trainer::Create(o, dir, /*resume=*/false))->Run(nullptr).ok());
  std::set<std::string> kept;
  for (const auto& entry : std::filesystem::directory_iterator(dir + "/checkpoints")) {
    kept.insert(entry.path().filename().string());
  }
  EXPECT_EQ(kept, (std::set<std::string>{"update-000000040.pt", "update-000000080.pt", "update-000000120.pt"}));
  for (int64_t u : {40, 80, 120}) {
    absl::StatusOr<std::unique_ptr<Learner>> l =
        Learner::Load(fmt::format("{}/checkpoints/update-{:09}.pt", dir, u), o.learner);
    ASSERT_TRUE(l.ok()) << l.status();
    EXPECT_EQ((*l)->updates(), u);
  }

  // A second session (a resume) appends its own entry; --config reads the file back as the same options.
  ASSERT_TRUE((*Trainer::Create(o, dir, /*resume=*/true))->Run(nullptr).ok());
  const nlohmann::json config = nlohmann::json::parse(desac::testing::ReadFile(dir + "/config.json"));
  ASSERT_EQ(config["provenance"].size(), 2u);
  EXPECT_EQ(config["provenance"][0]["from_update"], 0);
  EXPECT_EQ(config["provenance"][1]["from_update"], 120);
  for (const nlohmann::json& session : config["provenance"]) {
    const std::string commit = session["commit"];
    EXPECT_TRUE(commit == "unknown" ||
                (commit.size() == 40 && commit.find_first_not_of("0123456789abcdef") == std::string::npos))
        << commit;
    EXPECT_TRUE(session["dirty"].is_boolean() || session["dirty"].is_null());
    EXPECT_TRUE(std::set<std::string>({"avx512", "avx2", "baseline"}).count(session["isa"]));
    EXPECT_GE(session["torch_threads"].get<int>(), 1);
    EXPECT_FALSE(session["compiler"].get<std::string>().empty());
  }
  TrainOptions read;
  ASSERT_TRUE(FromJson(config, &read).ok());
  EXPECT_EQ(nlohmann::json(read), nlohmann::json(o));
}

TEST(Trainer, BestEvaluationIsTheLowestUpperBoundOfTheLastStageThenTheHigherReturn) {
  PeriodicEval best;
  best.curriculum_stage = 2;
  best.detection_upper95 = 0.05;
  best.return_mean = 90;
  PeriodicEval c = best;
  c.curriculum_stage = 1;
  c.detection_upper95 = 0.0;  // far safer, but not yet against the final radar
  EXPECT_FALSE(BetterEvaluation(c, &best, 2));
  EXPECT_FALSE(BetterEvaluation(c, nullptr, 2));
  c.curriculum_stage = 2;
  EXPECT_TRUE(BetterEvaluation(c, nullptr, 2));
  EXPECT_TRUE(BetterEvaluation(c, &best, 2));
  c.detection_upper95 = 0.06;
  c.return_mean = 101;  // a better return does not buy a looser bound
  EXPECT_FALSE(BetterEvaluation(c, &best, 2));
  c.detection_upper95 = 0.05;
  EXPECT_TRUE(BetterEvaluation(c, &best, 2));
  c.return_mean = 90;  // a tie keeps the earlier one
  EXPECT_FALSE(BetterEvaluation(c, &best, 2));
}

TEST(Trainer, EvaluatesPeriodicallyAndKeepsTheBestCheckpoint) {
  const std::string dir = ::testing::TempDir() + "trainer_periodic_run";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.eval_every = 40;  // updates 40 (stage 0), 80 and 120 (stage 1, the last)
  o.eval_episodes_periodic = 20;
  std::vector<PeriodicEval> seen;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
    ASSERT_TRUE(t->Run(nullptr, [&](const PeriodicEval& e) { seen.push_back(e); }).ok());
  }
  std::vector<nlohmann::json> evals;
  for (const nlohmann::json& row : ReadLines(dir + "/metrics.jsonl")) {
    if (row.value("kind", "") == "eval") evals.push_back(row);
  }
  ASSERT_EQ(evals.size(), 3u);
  ASSERT_EQ(seen.size(), 3u);
  int64_t best_update = -1;
  double best_upper = 2, best_return = 0;
  for (size_t i = 0; i < evals.size(); ++i) {
    const nlohmann::json& e = evals[i];
    EXPECT_EQ(e["update"], 40 * static_cast<int64_t>(i + 1));
    EXPECT_EQ(seen[i].update, e["update"].get<int64_t>());
    EXPECT_EQ(e["episodes"], 20);
    EXPECT_EQ(e["detection_scale"], 9.0);  // always the final radar
    EXPECT_EQ(e["curriculum_stage"], i == 0 ? 0 : 1);
    EXPECT_DOUBLE_EQ(e["detection_rate"].get<double>(), e["detected"].get<double>() / 20);
    EXPECT_EQ(e["detection_upper95"].get<double>(), common::WilsonInterval(e["detected"].get<int64_t>(), 20).second);
    const double upper = e["detection_upper95"], ret = e["return_mean"];
    const bool expect_best = i > 0 && (upper < best_upper || (upper == best_upper && ret > best_return));
    EXPECT_EQ(e["best"].get<bool>(), expect_best) << "evaluation at update " << e["update"];
    if (expect_best) {
      best_update = e["update"];
      best_upper = upper;
      best_return = ret;
    }
  }
  ASSERT_GE(best_update, 80);
  ASSERT_TRUE(std::filesystem::exists(dir + "/best.pt"));
  // best.pt is the checkpoint as it was evaluated.
  EXPECT_EQ((*Learner::Load(dir + "/best.pt", o.learner))->updates(), best_update);
  const nlohmann::json last_extra = nlohmann::json::parse(*Learner::ReadExtra(dir + "/checkpoint.pt"));
  EXPECT_EQ(last_extra["best_eval"]["update"], best_update);
  std::ifstream eval_file(dir + "/eval.json");
  const nlohmann::json eval = nlohmann::json::parse(eval_file);
  EXPECT_EQ(eval["update"], 120);
  EXPECT_EQ(eval["best"]["update"], best_update);
  EXPECT_EQ(eval["best"]["episodes"], 30);  // the final evaluation's episodes, not the periodic ones
  // Resumed, the run still knows its best.
  std::unique_ptr<Trainer> resumed = *Trainer::Create(o, dir, true);
  ASSERT_TRUE(resumed->Run(nullptr).ok());
  EXPECT_EQ(nlohmann::json::parse(*Learner::ReadExtra(dir + "/checkpoint.pt"))["best_eval"]["update"], best_update);
}

TEST(Trainer, StopEndsTheRunWithACheckpointThatResumes) {
  const std::string dir = ::testing::TempDir() + "trainer_stop_run";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.updates = 1'000'000;
  o.log_every = 20;
  o.samples_per_insert = 1;  // 32 env steps an update, so that episodes end before the stop
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
  int64_t stopped_at = 0;
  ASSERT_TRUE(t->Run([&](const TrainProgress& p) {
                 if (p.updates >= 40) {
                   stopped_at = p.updates;
                   t->Stop();
                 }
               }).ok());
  ASSERT_GE(stopped_at, 40);
  EXPECT_FALSE(std::filesystem::exists(dir + "/eval.json"));  // no evaluation when stopped
  nlohmann::json extra = nlohmann::json::parse(*Learner::ReadExtra(dir + "/checkpoint.pt"));
  const int64_t env_steps = extra["env_steps"];
  const TrainStatus at_stop = t->Status();
  ASSERT_GT(at_stop.episodes, 0);
  std::unique_ptr<Trainer> resumed = *Trainer::Create(o, dir, true);
  // The recent-episode window comes back with the counters: the same return
  // and detection rate, not an empty window's zeros.
  const TrainStatus at_resume = resumed->Status();
  EXPECT_EQ(at_resume.episodes, at_stop.episodes);
  EXPECT_EQ(at_resume.recent_return_mean, at_stop.recent_return_mean);
  EXPECT_EQ(at_resume.recent_detection_rate, at_stop.recent_detection_rate);
  EXPECT_NE(at_resume.recent_return_mean, 0.0);
  EXPECT_EQ(extra["recent_episodes"].size(), std::min<size_t>(at_stop.episodes, 100));
  int64_t first_update = -1, first_env_steps = -1;
  ASSERT_TRUE(resumed
                  ->Run([&](const TrainProgress& p) {
                    if (first_update < 0) {
                      first_update = p.updates;
                      first_env_steps = p.env_steps;
                    }
                    resumed->Stop();
                  })
                  .ok());
  EXPECT_GT(first_update, stopped_at);
  EXPECT_GE(first_env_steps, env_steps);
}

// The in-process replay is saved beside each checkpoint and restored on
// resume: a run resumed from its last checkpoint samples what that run held,
// not a buffer refilled from the resumed policy.
TEST(Trainer, AResumedRunGoesOnWithTheReplayItsCheckpointHeld) {
  const std::string dir = ::testing::TempDir() + "trainer_replay_resume";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.eval_episodes = 0;
  o.eval_every = 0;
  int64_t held = 0;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
    ASSERT_TRUE(t->Run(nullptr).ok());
    held = t->Status().replay_size;
  }
  ASSERT_GE(held, o.min_replay_size);
  const std::string snapshot = dir + "/replay.snapshot";
  std::unique_ptr<replay::ReplayBuffer> saved = *replay::ReplayBuffer::Create(o.ReplayOptions());
  ASSERT_TRUE(saved->Restore(testing::ReadFile(snapshot)).ok());
  EXPECT_EQ(saved->Info().size, held);
  EXPECT_EQ(saved->Info().inserted, held);     // the capacity (150,000) evicted nothing
  EXPECT_EQ(saved->Info().sampled, 120 * 32);  // one batch of 32 per update

  EXPECT_EQ((*Trainer::Create(o, dir, true))->Status().replay_size, held);

  // A damaged snapshot stops the resume, says where and what to do, and stays.
  std::ofstream(snapshot, std::ios::trunc) << "not a snapshot";
  const absl::StatusOr<std::unique_ptr<Trainer>> damaged = Trainer::Create(o, dir, true);
  EXPECT_EQ(damaged.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(damaged.status().message().find(snapshot), std::string::npos) << damaged.status();
  EXPECT_NE(damaged.status().message().find("remove it"), std::string::npos) << damaged.status();
  EXPECT_EQ(testing::ReadFile(snapshot), "not a snapshot");

  // A run written before snapshots existed resumes with an empty replay.
  std::filesystem::remove(snapshot);
  EXPECT_EQ((*Trainer::Create(o, dir, true))->Status().replay_size, 0);
}

// A second run started on an existing one's directory is refused and leaves
// its checkpoint as it was; resuming drops the metrics rows written after the
// checkpoint (as after a crash), since they will come again.
TEST(Trainer, NeverOverwritesARunAndResumesWithoutDuplicateRows) {
  const std::string dir = ::testing::TempDir() + "trainer_no_clobber";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.eval_episodes = 0;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
    ASSERT_TRUE(t->Run(nullptr).ok());
  }
  const std::string before = testing::ReadFile(dir + "/checkpoint.pt");
  const absl::StatusOr<std::unique_ptr<Trainer>> again = Trainer::Create(o, dir, false);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(again.status().message().find("--resume"), std::string::npos) << again.status();
  EXPECT_EQ(testing::ReadFile(dir + "/checkpoint.pt"), before);

  const size_t rows = ReadLines(dir + "/metrics.jsonl").size();
  std::ofstream(dir + "/metrics.jsonl", std::ios::app) << R"({"update": 160, "critic_loss": 1})"
                                                       << "\n"
                                                       << R"({"kind": "eval", "update": 200})"
                                                       << "\n";
  std::unique_ptr<Trainer> resumed = *Trainer::Create(o, dir, true);  // the checkpoint is at update 120
  const std::vector<nlohmann::json> kept = ReadLines(dir + "/metrics.jsonl");
  ASSERT_EQ(kept.size(), rows);
  for (const nlohmann::json& row : kept) EXPECT_LE(row["update"].get<int64_t>(), 120);
}

// A full disk behind the checkpoint's temporary (a link to /dev/full): the
// save fails with the error logged and the old file whole and loadable, and
// training goes on; the failed temporary goes with the error, so the next
// checkpoint is written.
TEST(Trainer, ACheckpointOnAFullDiskFailsAloneAndTrainingGoesOn) {
  if (!std::filesystem::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  const std::string dir = ::testing::TempDir() + "trainer_full_disk";
  std::filesystem::remove_all(dir);
  const std::string checkpoint = dir + "/checkpoint.pt", tmp = checkpoint + ".tmp";
  TrainOptions o = Tiny();
  o.eval_episodes = 0;
  o.eval_every = 0;
  o.updates = 180;
  o.checkpoint_every = 60;
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
  std::filesystem::create_symlink("/dev/full", tmp);  // after start-up, which removes temporaries
  int64_t last = 0;
  const absl::Status run = t->Run([&](const TrainProgress& p) { last = p.updates; });
  ASSERT_TRUE(run.ok()) << run;
  EXPECT_EQ(last, 180);
  EXPECT_FALSE(std::filesystem::is_symlink(tmp));
  std::unique_ptr<Learner> learner = *Learner::Load(checkpoint, o.learner);
  EXPECT_EQ(learner->updates(), 180);

  const std::string before = testing::ReadFile(checkpoint);
  std::filesystem::create_symlink("/dev/full", tmp);
  const absl::Status full = learner->Save(checkpoint, "{}");
  EXPECT_EQ(full.code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(full.message().find("No space left on device"), std::string::npos) << full;
  EXPECT_EQ(testing::ReadFile(checkpoint), before);
  EXPECT_FALSE(std::filesystem::is_symlink(tmp));
  EXPECT_EQ(Learner::Load(checkpoint, o.learner).value()->updates(), 180);
}

// A learner killed after publishing version V restarts from an older
// checkpoint: its publications continue above V, and every run records the
// newest version it published.
TEST(Trainer, PublishedVersionsOnlyGrowAcrossAResume) {
  const std::string dir = ::testing::TempDir() + "trainer_versions";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.eval_episodes = 0;
  o.eval_every = 0;
  o.updates = 1'000'000;
  o.push_every = 20;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
    ASSERT_TRUE(t->Run([&](const TrainProgress& p) {
                   if (p.updates >= 80) t->Stop();
                 }).ok());
  }
  const int64_t saved = Learner::Load(dir + "/checkpoint.pt", o.learner).value()->updates();
  ASSERT_GE(saved, 80);
  EXPECT_EQ(testing::ReadFile(dir + "/published_version"), fmt::format("{}\n", saved / 20 * 20));
  // As if the lost run had gone on to publish version saved + 500.
  std::ofstream(dir + "/published_version") << saved + 500 << "\n";
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, true);
  EXPECT_EQ(t->board().Latest().weights->version, saved + 501);
  ASSERT_TRUE(t->Run([&](const TrainProgress& p) {
                 if (p.updates >= saved + 40) t->Stop();
               }).ok());
  EXPECT_GE(t->Status().policy_version, saved + 521);
  const int64_t now = std::stoll(testing::ReadFile(dir + "/published_version"));
  EXPECT_EQ(now, t->Status().policy_version);
  // Metrics rows stay one per update across the resume.
  std::set<int64_t> updates;
  for (const nlohmann::json& row : ReadLines(dir + "/metrics.jsonl")) {
    if (row.contains("critic_loss")) {
      EXPECT_TRUE(updates.insert(row["update"].get<int64_t>()).second) << row;
    }
  }
}

// A crash mid-write leaves a temporary; the next start removes it.
// Batches of a script: row values all 0 (what the environment can produce),
// with versions from `versions` in turn, the last one repeated.
class ScriptedSource final : public replay::BatchSource {
 public:
  ScriptedSource(const EnvSpec& spec, std::vector<int64_t> versions) : spec_(spec), versions_(std::move(versions)) {}
  absl::Status Sample(int64_t n, replay::Transitions* out, replay::Clock::time_point) override {
    *out = replay::Transitions(spec_);
    const std::vector<float> zeros(spec_.observation_size + spec_.action_size, 0.0f);
    const int64_t version = versions_[std::min(next_++, versions_.size() - 1)];
    for (int64_t i = 0; i < n; ++i) {
      out->Append(zeros.data(), zeros.data() + spec_.observation_size, 0.0f, zeros.data(), false, version);
    }
    return absl::OkStatus();
  }
  void Close() override {}
  replay::ReplayInfo Info() const override { return {}; }

 private:
  const EnvSpec spec_;
  const std::vector<int64_t> versions_;
  size_t next_ = 0;
};

// A batch the environment cannot have produced (here a negative version) is
// refused, counted and skipped; the run stops with an error once
// max_skipped_in_a_row come one after the other, with a checkpoint of what it
// learned; a run stopped so before its first update writes none.
TEST(Trainer, RefusedBatchesAreSkippedAndTooManyInARowStopTheRun) {
  const std::string dir = ::testing::TempDir() + "trainer_refused_batches";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.actor_threads = 0;
  o.eval_every = 0;
  o.max_skipped_in_a_row = 4;
  const int64_t bad = -1;  // good, good, good, refused, good, good, then refused for ever
  auto source = std::make_unique<ScriptedSource>(o.Spec(), std::vector<int64_t>{0, 0, 0, bad, 1, 2, bad});
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false, std::move(source));
  const absl::Status s = t->Run(nullptr);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_NE(s.message().find("stopping after 4 updates in a row skipped"), std::string::npos) << s;
  EXPECT_NE(s.message().find("transition 0: weights version is negative"), std::string::npos) << s;
  const TrainStatus status = t->Status();
  EXPECT_EQ(status.updates, 5);
  EXPECT_EQ(status.refused_batches, 5);
  EXPECT_EQ(status.skipped_updates, 0);
  EXPECT_TRUE(Learner::Load(dir + "/checkpoint.pt", {}).ok());

  const std::string never = ::testing::TempDir() + "trainer_refused_from_the_start";
  std::filesystem::remove_all(never);
  std::unique_ptr<Trainer> stopped =
      *Trainer::Create(o, never, false, std::make_unique<ScriptedSource>(o.Spec(), std::vector<int64_t>{bad}));
  EXPECT_EQ(stopped->Run(nullptr).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(stopped->Status().updates, 0);
  EXPECT_FALSE(std::filesystem::exists(never + "/checkpoint.pt"));
}

// A replay shared with an earlier run holds transitions of its versions: the
// first batch that carries one newer than the learner's (400 against 2)
// raises the learner's versions above it, publishing at once, and nothing is
// refused; versions only grow from there.
TEST(Trainer, AReplaysNewerVersionsRaiseTheLearnersAboveThem) {
  const std::string dir = ::testing::TempDir() + "trainer_newer_versions";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.actor_threads = 0;
  o.eval_every = 0;
  o.updates = 6;
  o.push_every = 1000;  // only the raise and the end publish
  auto source = std::make_unique<ScriptedSource>(o.Spec(), std::vector<int64_t>{0, 0, 400, 3});
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false, std::move(source));
  ASSERT_TRUE(t->Run(nullptr).ok());
  const TrainStatus status = t->Status();
  EXPECT_EQ(status.updates, 6);
  EXPECT_EQ(status.refused_batches, 0);
  // Raised to 401 before the third update (updates 2, base 399), 6 updates: 405.
  EXPECT_EQ(status.policy_version, 405);
  EXPECT_EQ((*Learner::Load(dir + "/checkpoint.pt", {}))->policy_version(), 405);
}

// Updates that meet a non-finite value are skipped without a weight becoming
// non-finite; too many in a row stop the run, whose checkpoint still loads.
TEST(Trainer, NonFiniteUpdatesAreSkippedAndTooManyInARowStopTheRun) {
  const std::string dir = ::testing::TempDir() + "trainer_non_finite";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.learner.actor_lr = o.learner.critic_lr = 1e36;  // ~1e37 weights after one step: the next pass overflows
  o.eval_every = 0;
  o.max_skipped_in_a_row = 3;
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
  const absl::Status s = t->Run(nullptr);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_NE(s.message().find("stopping after 3 updates in a row skipped"), std::string::npos) << s;
  EXPECT_NE(s.message().find("not finite: "), std::string::npos) << s;
  const TrainStatus status = t->Status();
  EXPECT_GE(status.skipped_updates, 3);
  EXPECT_EQ(status.refused_batches, 0);
  EXPECT_EQ(status.updates, 0);  // the first update's second pass already overflows
  // Nothing learned: no checkpoint, which a --resume would take for a run.
  EXPECT_FALSE(std::filesystem::exists(dir + "/checkpoint.pt"));
}

TEST(Trainer, RemovesTheTemporariesACrashLeft) {
  const std::string dir = ::testing::TempDir() + "trainer_stale_tmp";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.eval_episodes = 0;
  o.eval_every = 0;
  o.updates = 40;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, false);
    ASSERT_TRUE(t->Run(nullptr).ok());
  }
  std::ofstream(dir + "/checkpoint.pt.tmp") << "half a checkpoint";
  std::ofstream(dir + "/metrics.jsonl.tmp") << "{\"upd";
  std::ofstream(dir + "/notes.txt") << "mine";
  o.updates = 80;
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, true);
  EXPECT_FALSE(std::filesystem::exists(dir + "/checkpoint.pt.tmp"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/metrics.jsonl.tmp"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/notes.txt"));
}

TEST(Trainer, RefusesBadOptionsAndMissingCheckpoints) {
  TrainOptions o = Tiny();
  o.min_replay_size = 10;  // below one batch
  EXPECT_EQ(Trainer::Create(o, ::testing::TempDir() + "x", false).status().code(), absl::StatusCode::kInvalidArgument);
  const std::string empty = ::testing::TempDir() + "trainer_empty";
  std::filesystem::create_directories(empty);
  EXPECT_EQ(Trainer::Create(Tiny(), empty, true).status().code(), absl::StatusCode::kNotFound);
}

// The dashboard's figures of a run, from its checkpoint: twelve paths from
// the start, each step the speed's 1/3 nmi long; the 46 x 41 maps of u_e and
// u_a (non-negative); the same answer until a new checkpoint; none for SAC's
// critics or before any checkpoint.
TEST(DashboardFigures, DrawTheNewestCheckpointsPathsAndMaps) {
  const std::string dir = ::testing::TempDir() + "trainer_test_figures";
  std::filesystem::remove_all(dir);
  DashboardFigures figures;
  EXPECT_EQ(figures.Get(dir, "trajectories").status().code(), absl::StatusCode::kNotFound);
  TrainOptions o = Tiny();
  o.eval_every = 0;
  o.eval_episodes = 0;
  ASSERT_TRUE((*Trainer::Create(o, dir, /*resume=*/false))->Run(nullptr).ok());

  const absl::StatusOr<std::string> trajectories = figures.Get(dir, "trajectories");
  ASSERT_TRUE(trajectories.ok()) << trajectories.status();
  const nlohmann::json t = nlohmann::json::parse(*trajectories);
  ASSERT_EQ(t["paths"].size(), 12u);
  EXPECT_EQ(t["start"]["x"], 45.0);
  EXPECT_EQ(t["radar"]["x"], 20.0);
  for (const nlohmann::json& path : t["paths"]) {
    ASSERT_GE(path.size(), 4u);
    EXPECT_EQ(path[0], 45.0);
    EXPECT_EQ(path[1], 0.0);
    for (size_t i = 2; i + 1 < path.size(); i += 2) {
      const double dx = path[i].get<double>() - path[i - 2].get<double>();
      const double dy = path[i + 1].get<double>() - path[i - 1].get<double>();
      ASSERT_NEAR(std::hypot(dx, dy), 1.0 / 3.0, 1e-4) << "step " << i / 2;
    }
  }
  const absl::StatusOr<std::string> uncertainty = figures.Get(dir, "uncertainty");
  ASSERT_TRUE(uncertainty.ok()) << uncertainty.status();
  const nlohmann::json u = nlohmann::json::parse(*uncertainty);
  EXPECT_EQ(u["xs"].size(), 46u);
  EXPECT_EQ(u["ys"].size(), 41u);
  for (const char* key : {"epistemic", "aleatoric"}) {
    ASSERT_EQ(u[key].size(), 46u * 41u) << key;
    for (const nlohmann::json& v : u[key]) ASSERT_GE(v.get<double>(), 0.0) << key;
  }
  EXPECT_EQ(*figures.Get(dir, "trajectories"), *trajectories);
  EXPECT_EQ(figures.Get(dir, "table1").status().code(), absl::StatusCode::kInvalidArgument);

  const std::string sac_dir = dir + "-sac";
  std::filesystem::remove_all(sac_dir);
  o.learner.network.algo = model::Algo::kSac;
  ASSERT_TRUE((*Trainer::Create(o, sac_dir, /*resume=*/false))->Run(nullptr).ok());
  EXPECT_TRUE(figures.Get(sac_dir, "trajectories").ok());
  EXPECT_EQ(figures.Get(sac_dir, "uncertainty").status().code(), absl::StatusCode::kFailedPrecondition);
}

// While one figure computes (held here until the test lets it go), a figure
// already computed for its checkpoint is answered at once, and a second
// uncomputed one waits its turn: computations never overlap. The cache was
// once read under the computation's lock, so every answer waited.
TEST(DashboardFigures, ACachedFigureIsAnsweredWhileAnotherComputes) {
  const std::string dir = ::testing::TempDir() + "trainer_test_figures_lock";
  for (const char* run : {"/a", "/b", "/c"}) {
    std::filesystem::create_directories(dir + run);
    std::ofstream(dir + run + "/checkpoint.pt") << "weights";
  }
  absl::Notification release_a, a_started;
  std::atomic<int> running{0}, most{0}, computed{0};
  DashboardFigures figures([&](const std::string& checkpoint, const std::string&) -> absl::StatusOr<std::string> {
    most = std::max(most.load(), ++running);
    ++computed;
    if (checkpoint.find("/a/") != std::string::npos) {
      a_started.Notify();
      release_a.WaitForNotification();
    }
    --running;
    return checkpoint;
  });
  ASSERT_TRUE(figures.Get(dir + "/b", "trajectories").ok());  // b is cached
  auto a = std::async(std::launch::async, [&] { return figures.Get(dir + "/a", "trajectories"); });
  a_started.WaitForNotification();
  auto b = std::async(std::launch::async, [&] { return figures.Get(dir + "/b", "trajectories"); });
  EXPECT_EQ(b.wait_for(std::chrono::seconds(30)), std::future_status::ready) << "a cached figure waited";
  auto c = std::async(std::launch::async, [&] { return figures.Get(dir + "/c", "trajectories"); });
  release_a.Notify();
  EXPECT_EQ(*b.get(), dir + "/b/checkpoint.pt");
  EXPECT_EQ(*a.get(), dir + "/a/checkpoint.pt");
  EXPECT_EQ(*c.get(), dir + "/c/checkpoint.pt");
  EXPECT_EQ(most.load(), 1);
  EXPECT_EQ(computed.load(), 3);  // b once, a, c
}

// An actor's rate on a clock of the test's own: reports of 100, 600 and 1,300
// cumulative steps at 0, 5 and 12 s (a 10 s window, samples at most every
// 0.5 s). The rate runs from the newest sample at least 10 s old, and is 0
// once the last report is more than 10 s old.
TEST(StepRate, RatesOverTheWindowAndZeroAfterSilence) {
  const Clock::time_point t0{};
  const auto at = [&](double s) {
    return t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
  };
  StepRate rate(std::chrono::seconds(10), std::chrono::milliseconds(500));
  EXPECT_EQ(rate.PerSecond(at(0)), 0);  // nothing reported
  rate.Report(at(0), 100);
  rate.Report(at(0.2), 150);  // within 0.5 s of the last sample: counted, not sampled
  rate.Report(at(5), 600);
  EXPECT_DOUBLE_EQ(rate.PerSecond(at(5)), (600 - 100) / 5.0);
  rate.Report(at(12), 1300);
  EXPECT_DOUBLE_EQ(rate.PerSecond(at(12)), (1300 - 100) / 12.0);    // from 0 s, the newest sample >= 10 s old
  rate.Report(at(12.2), 1350);                                      // counted, not sampled
  EXPECT_DOUBLE_EQ(rate.PerSecond(at(15)), (1350 - 600) / 10.0);    // from 5 s
  EXPECT_DOUBLE_EQ(rate.PerSecond(at(21.5)), (1350 - 600) / 16.5);  // 9.3 s after the last report: still counted
  // 10.3 s after the last report: 0, though the 12 s sample and the unsampled
  // report at 12.2 s would still give (1350 - 1300) / 10.5.
  EXPECT_EQ(rate.PerSecond(at(22.5)), 0);
  EXPECT_EQ(rate.PerSecond(at(32)), 0);  // 20 s of silence
  rate.Report(at(33), 1400);             // back: from the 12 s sample
  EXPECT_DOUBLE_EQ(rate.PerSecond(at(33)), (1400 - 1300) / 21.0);
}

// Each actor's steps as it reported them: the embedded job's one thread has
// every step of the run; a remote actor's reports add up by its id.
TEST(Trainer, CountsEachActorsStepsByItsId) {
  const std::string dir = ::testing::TempDir() + "trainer_test_actors";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.eval_every = 0;
  o.eval_episodes = 0;
  std::unique_ptr<Trainer> t = *Trainer::Create(o, dir, /*resume=*/false);
  ASSERT_TRUE(t->Run(nullptr).ok());
  std::vector<ActorActivity> actors = t->Actors();
  ASSERT_EQ(actors.size(), 1u);
  EXPECT_EQ(actors[0].actor_id, 0);
  EXPECT_EQ(actors[0].env_steps, t->Status().env_steps);
  EXPECT_GT(actors[0].env_steps_per_second, 0);
  t->ReportEpisodes(7, 100, {});
  t->ReportEpisodes(7, 28, {});
  actors = t->Actors();
  ASSERT_EQ(actors.size(), 2u);
  EXPECT_EQ(actors[1].actor_id, 7);
  EXPECT_EQ(actors[1].env_steps, 128);
  EXPECT_GE(actors[1].seconds_since_report, 0);
  EXPECT_LT(actors[1].seconds_since_report, 60);  // reported just now, on a clock that moves forward
  EXPECT_EQ(t->Status().env_steps, actors[0].env_steps + 128);
}

}  // namespace
}  // namespace desac::job
