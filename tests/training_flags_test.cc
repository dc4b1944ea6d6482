// The text of `desac train`'s progress line.
#include "cli/training_flags.h"

#include <string>

#include "gtest/gtest.h"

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

}  // namespace
}  // namespace desac::cli
