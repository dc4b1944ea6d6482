#include <filesystem>
#include <fstream>

#include "gtest/gtest.h"
#include "learner/trainer.h"
#include "nlohmann/json.hpp"

namespace desac::learner {
namespace {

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
  EXPECT_EQ(PresetOptions("slow").status().code(), absl::StatusCode::kInvalidArgument);
  TrainOptions o = Tiny();
  TrainOptions back = *PresetOptions("paper");
  ASSERT_TRUE(FromJson(nlohmann::json(o), &back).ok());
  EXPECT_EQ(nlohmann::json(back), nlohmann::json(o));
  EXPECT_NE(FromJson(nlohmann::json{{"update", 5}}, &back).message().find("unknown train option 'update'"),
            std::string::npos);
  EXPECT_FALSE(FromJson(nlohmann::json{{"curriculum", "9@5"}}, &back).ok());
}

TEST(Trainer, WritesMetricsCheckpointAndEvaluationThenResumes) {
  const std::string dir = ::testing::TempDir() + "trainer_test_run";
  std::filesystem::remove_all(dir);
  std::vector<TrainProgress> seen;
  {
    std::unique_ptr<Trainer> t = *Trainer::Create(Tiny(), dir, /*resume=*/false);
    ASSERT_TRUE(t->Run([&](const TrainProgress& p) { seen.push_back(p); }).ok());
  }
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen.back().updates, 120);
  EXPECT_EQ(seen[0].detection_scale, 1.0f);
  EXPECT_EQ(seen.back().detection_scale, 9.0f);
  EXPECT_EQ(seen.back().curriculum_stage, 1);
  // Warm-up, then 4 env steps per update (samples_per_insert 64 / batch... at least the minimum).
  EXPECT_GE(seen.back().env_steps, 300);
  const std::vector<nlohmann::json> rows = ReadLines(dir + "/metrics.jsonl");
  ASSERT_EQ(rows.size(), 3u);
  for (const char* key : {"update", "env_steps", "critic_loss", "actor_loss", "alpha", "epistemic_mean",
                          "aleatoric_mean", "recent_return_mean", "recent_detection_rate",
                          "detection_scale", "updates_per_second"}) {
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
  ASSERT_TRUE(resumed->Run(nullptr).ok());      // budget already spent: no new updates
  EXPECT_EQ(ReadLines(dir + "/metrics.jsonl").size(), 3u);
}

TEST(Trainer, StopEndsTheRunWithACheckpointThatResumes) {
  const std::string dir = ::testing::TempDir() + "trainer_stop_run";
  std::filesystem::remove_all(dir);
  TrainOptions o = Tiny();
  o.updates = 1'000'000;
  o.log_every = 20;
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
  std::unique_ptr<Trainer> resumed = *Trainer::Create(o, dir, true);
  int64_t first_update = -1, first_env_steps = -1;
  ASSERT_TRUE(resumed->Run([&](const TrainProgress& p) {
                       if (first_update < 0) {
                         first_update = p.updates;
                         first_env_steps = p.env_steps;
                       }
                       resumed->Stop();
                     }).ok());
  EXPECT_GT(first_update, stopped_at);
  EXPECT_GE(first_env_steps, env_steps);
}

TEST(Trainer, RefusesBadOptionsAndMissingCheckpoints) {
  TrainOptions o = Tiny();
  o.min_replay_size = 10;  // below one batch
  EXPECT_EQ(Trainer::Create(o, ::testing::TempDir() + "x", false).status().code(),
            absl::StatusCode::kInvalidArgument);
  const std::string empty = ::testing::TempDir() + "trainer_empty";
  std::filesystem::create_directories(empty);
  EXPECT_EQ(Trainer::Create(Tiny(), empty, true).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace desac::learner
