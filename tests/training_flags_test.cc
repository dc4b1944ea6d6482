// The text of `desac train`'s progress line.
#include "cli/training_flags.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "fmt/format.h"
#include "fmt/ranges.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

job::TrainProgress Progress(int64_t episodes) {
  job::TrainProgress p;
  p.updates = 5000;
  p.total_updates = 1000000;
  p.env_steps = 6000;
  p.episodes = episodes;
  p.updates_per_second = 40;
  p.env_steps_per_second = 800;
  p.eta_seconds = 995000 / 40.0;  // 24,875 s
  p.recent_return = 94.3;
  p.recent_detection_rate = 0.07;
  p.last.alpha = 0.0099f;
  p.last.epistemic_mean = 0.174f;
  p.last.aleatoric_mean = 368;
  p.last.critic_loss = 84.9f;
  p.detection_scale = 4;
  return p;
}

TEST(ProgressLine, ShowsTheWindowsReturnAndDetectionRate) {
  EXPECT_EQ(ProgressLine(Progress(12)),
            "    5000/1000000 updates   0.5%  env      6000    40.0 upd/s      800 env/s  ETA   6h54m"
            "  return  94.30  detect 0.07  alpha 0.0099  u_e 0.174  u_a 368  critic 84.9  scale 4");
}

TEST(ProgressLine, ShowsADashBeforeAnyEpisodeHasEnded) {
  const std::string line = ProgressLine(Progress(0));
  EXPECT_NE(line.find("  return      -  detect    -  alpha 0.0099"), std::string::npos) << line;
  EXPECT_EQ(line.size(), ProgressLine(Progress(12)).size()) << "the columns stay where they were";
}

// Every flag of `desac train` but --env (which picks a preset; tested below)
// sets the field a user expects, at the scale the help says: a literal table
// of flag, value and the JSON field it must give (not derived from the option
// tables), and exactly these flags exist.
TEST(TrainingFlags, EveryFlagSetsItsFieldAtItsScale) {
  struct Row {
    std::vector<std::string> args;
    std::string pointer;  // JSON pointer into the resolved options
    nlohmann::json expected;
  };
  const std::vector<Row> rows = {
      {{"--curriculum", "1@0,9@7"}, "/curriculum", "1@0,9@7"},
      {{"--updates", "1234"}, "/updates", 1234},
      {{"--actors", "3"}, "/actor_threads", 3},
      {{"--envs", "5"}, "/envs_per_actor", 5},
      {{"--push-every", "7"}, "/push_every", 7},
      {{"--eval-episodes", "11"}, "/eval_episodes", 11},
      {{"--eval-every", "13"}, "/eval_every", 13},
      {{"--checkpoint-every", "23"}, "/checkpoint_every", 23},
      {{"--keep-checkpoints"}, "/keep_checkpoints", true},
      {{"--time-limit", "17"}, "/time_limit", 17},
      {{"--turn-rate-deg", "3"}, "/max_turn", 3 * M_PI / 180},
      {{"--hide-radar-distance"}, "/observe_radar_distance", false},
      {{"--algo", "sac"}, "/learner/algo", "sac"},
      {{"--critics", "5"}, "/learner/critics", 5},
      {{"--beta", "0.25"}, "/learner/beta", 0.25},
      {{"--epistemic-weight", "0.5"}, "/learner/epistemic_weight", 0.5},
      {{"--aleatoric-weight", "-0.125"}, "/learner/aleatoric_weight", -0.125},
      {{"--intrinsic-at", "current"}, "/learner/intrinsic_at", "current"},
      {{"--mask-intrinsic-on-terminal"}, "/learner/mask_intrinsic_on_terminal", true},
      {{"--seed", "19"}, "/learner/seed", 19},
      {{"--threads", "2"}, "/learner/workers", 2},
  };
  const nlohmann::json fast = *job::PresetOptions("fast");
  for (const Row& row : rows) {
    CLI::App app;
    TrainingFlags flags;
    AddTrainingFlags(&app, &flags, /*embedded=*/true);
    std::vector<const char*> argv = {"train"};
    for (const std::string& a : row.args) argv.push_back(a.c_str());
    ASSERT_NO_THROW(app.parse(static_cast<int>(argv.size()), argv.data())) << row.args[0];
    const absl::StatusOr<job::TrainOptions> built = BuildTrainOptions(flags);
    ASSERT_TRUE(built.ok()) << row.args[0] << ": " << built.status();
    nlohmann::json got = *built, expected = fast;
    const nlohmann::json::json_pointer at(row.pointer);
    ASSERT_NE(fast.at(at), row.expected) << row.args[0] << " must be tried at a value other than the preset's";
    if (row.expected.is_number_float()) {
      EXPECT_NEAR(got.at(at).get<double>(), row.expected.get<double>(), 1e-7) << row.args[0];
      got[at] = row.expected;  // the float check is done; the rest must be untouched
    }
    expected[at] = row.expected;
    EXPECT_EQ(got, expected) << row.args[0] << " set something else too, or not " << row.pointer;
  }
  // The option tables' flags are exactly the table's (and --env).
  std::set<std::string> table_flags, tested;
  const auto collect = [&](const common::OptionInfo& info, auto&&) {
    if (info.flag != nullptr && std::string_view(info.key) != "env") table_flags.insert(info.flag);
  };
  job::TrainOptions options = *job::PresetOptions("fast");
  job::ForEachTrainOption(options, collect);
  learner::ForEachLearnerOption(options.learner, collect);
  for (const Row& row : rows) tested.insert(row.args[0]);
  EXPECT_EQ(table_flags, tested);
  EXPECT_EQ(tested.size(), 21u);
}

TEST(ProgressLine, ShowsNoDetectionForAnEnvironmentWithoutARadar) {
  job::TrainProgress p = Progress(12);
  p.detection_scale = 0;  // curriculum none
  EXPECT_EQ(ProgressLine(p),
            "    5000/1000000 updates   0.5%  env      6000    40.0 upd/s      800 env/s  ETA   6h54m"
            "  return  94.30  alpha 0.0099  u_e 0.174  u_a 368  critic 84.9");
}

// --env picks its environment's preset unless --preset is given, and a preset
// of another environment is refused naming both.
TEST(TrainingFlags, EnvChoosesItsPresetAndRefusesAnotherEnvironments) {
  TrainingFlags flags;
  flags.options["--env"] = "pendulum";
  absl::StatusOr<job::TrainOptions> o = BuildTrainOptions(flags);
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->preset, "pendulum");
  EXPECT_EQ(o->env.name, "pendulum");
  EXPECT_EQ(o->learner.network.observation_size, 3);
  EXPECT_TRUE(o->Validate().ok()) << o->Validate();

  flags.preset = "fast";
  EXPECT_EQ(BuildTrainOptions(flags).status().message(),
            "preset fast trains env radar, not pendulum (its preset: pendulum)");
  flags.options["--env"] = "cartpole";
  flags.preset.clear();
  EXPECT_EQ(BuildTrainOptions(flags).status().message(),
            "--env: unknown environment 'cartpole' (known: radar, pendulum)");

  TrainingFlags radar;  // no --env: the radar's fast preset
  EXPECT_EQ(BuildTrainOptions(radar)->preset, "fast");
  radar.options["--env"] = "pendulum";
  radar.options["--turn-rate-deg"] = "2";
  o = BuildTrainOptions(radar);
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->Validate().message(), "train option max_turn is the radar's; env pendulum has none");
}

}  // namespace
}  // namespace desac::cli
