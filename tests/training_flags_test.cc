// The text of `desac train`'s progress line.
#include "cli/training_flags.h"

#include <algorithm>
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

// Every flag of the option tables gives what its key gives in a --config
// file: one command line with each flag at a value other than the preset's,
// and one JSON with the same values under the keys, build the same options.
TEST(TrainingFlags, EveryFlagEqualsItsConfigKey) {
  CLI::App app;
  TrainingFlags flags;
  AddTrainingFlags(&app, &flags, /*embedded=*/true);
  std::vector<std::string> args = {"train"};
  nlohmann::json config = nlohmann::json::object(), learner = nlohmann::json::object();
  job::TrainOptions fast = *job::PresetOptions("fast");
  int flagged = 0;
  const auto visit = [&](bool is_learner) {
    return [&, is_learner](const common::OptionInfo& info, auto&& field) {
      // --env chooses the preset too (tested below), so it cannot go with fast's.
      if (info.flag == nullptr || std::string_view(info.key) == "env") return;
      ++flagged;
      using F = std::decay_t<decltype(field)>;
      nlohmann::json value;
      if constexpr (std::is_same_v<F, bool>) {
        args.push_back(info.flag);
        value = !field;
      } else if constexpr (common::IsChoice<F>::value) {
        value = field.names.back().first == common::OptionToJson(field) ? field.names.front().first
                                                                        : field.names.back().first;
        args.insert(args.end(), {info.flag, value.get<std::string>()});
      } else if constexpr (std::is_same_v<F, std::string>) {
        value = "1@0,9@7";
        args.insert(args.end(), {info.flag, value.get<std::string>()});
      } else {
        const double flag_value = std::min(info.max, std::max(info.min + 1, 3.0));  // in range, not a default
        args.insert(args.end(), {info.flag, fmt::format("{}", flag_value)});
        value = flag_value * info.flag_scale;
        if (std::is_integral_v<F>) value = static_cast<int64_t>(flag_value);
      }
      (is_learner ? learner : config)[info.key] = value;
    };
  };
  job::ForEachTrainOption(fast, visit(false));
  learner::ForEachLearnerOption(fast.learner, visit(true));
  config["learner"] = learner;
  EXPECT_GE(flagged, 18);
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  ASSERT_NO_THROW(app.parse(static_cast<int>(argv.size()), argv.data()));
  const absl::StatusOr<job::TrainOptions> from_flags = BuildTrainOptions(flags);
  ASSERT_TRUE(from_flags.ok()) << from_flags.status();
  job::TrainOptions from_config = *job::PresetOptions("fast");
  // The tables' ranges are wide; only Validate's cross-field checks could object.
  for (const auto& [key, value] : config.items()) {
    if (key == "learner") {
      for (const auto& [k, v] : value.items()) {
        ASSERT_TRUE(common::AssignJsonOption([&](auto&& f) { learner::ForEachLearnerOption(from_config.learner, f); },
                                             k, v, "learner")
                        .ok())
            << k;
      }
    } else {
      ASSERT_TRUE(
          common::AssignJsonOption([&](auto&& f) { job::ForEachTrainOption(from_config, f); }, key, value, "train")
              .ok())
          << key;
    }
  }
  EXPECT_EQ(nlohmann::json(*from_flags), nlohmann::json(from_config)) << fmt::format("{}", fmt::join(args, " "));
  EXPECT_NE(nlohmann::json(*from_flags), nlohmann::json(fast));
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
