#include "job/dashboard_figures.h"

#include <cmath>
#include <vector>

#include "eval/figures.h"
#include "fmt/format.h"
#include "job/run_files.h"
#include "nlohmann/json.hpp"

namespace desac::job {
namespace {

namespace fs = std::filesystem;

// As `desac plot`: twelve start headings, a radar too faint to detect, a
// 46 x 41 grid of the map (1 nmi apart).
const std::vector<double> kHeadings = {-170, -140, -110, -80, -50, -20, 10, 40, 70, 100, 130, 160};
constexpr float kRadarOff = 1e-6f;
constexpr int kGridX = 46, kGridY = 41;

absl::StatusOr<std::string> FromCheckpoint(const std::string& checkpoint, const std::string& figure) {
  absl::StatusOr<env::RadarEnvOptions> radar = TrainedRadar(checkpoint);
  if (!radar.ok()) return radar.status();
  if (figure == "trajectories") {
    env::RadarEnvOptions flying = *radar;
    flying.detection_scale = kRadarOff;
    absl::StatusOr<std::vector<std::vector<std::pair<float, float>>>> paths =
        eval::PolicyPaths(checkpoint, kHeadings, flying);
    if (!paths.ok()) return paths.status();
    nlohmann::json j = {
        {"radar", {{"x", radar->radar_x}, {"y", radar->radar_y}, {"detection_scale", radar->detection_scale}}},
        {"start", {{"x", radar->start_x}, {"y", radar->start_y}}},
        {"headings", kHeadings},
        {"paths", nlohmann::json::array()}};
    for (const auto& path : *paths) {
      std::vector<float> flat;
      for (const auto& [x, y] : path) {
        flat.push_back(x);
        flat.push_back(y);
      }
      j["paths"].push_back(flat);
    }
    return j.dump();
  }
  absl::StatusOr<eval::UncertaintyGrid> grid = eval::UncertaintyMap(checkpoint, 0.0f, 45.0f, kGridX, -20.0f, 20.0f,
                                                                    kGridY, static_cast<float>(-M_PI / 2), *radar);
  if (!grid.ok()) return grid.status();
  return nlohmann::json(
             {{"radar", {{"x", radar->radar_x}, {"y", radar->radar_y}, {"detection_scale", radar->detection_scale}}},
              {"xs", grid->xs},
              {"ys", grid->ys},
              {"epistemic", grid->epistemic},
              {"aleatoric", grid->aleatoric}})
      .dump();
}

}  // namespace

DashboardFigures::DashboardFigures() : DashboardFigures(FromCheckpoint) {}

DashboardFigures::DashboardFigures(Compute compute) : compute_(std::move(compute)) {}

std::optional<std::string> DashboardFigures::Cached(const Key& key, fs::file_time_type written) {
  absl::MutexLock lock(&mu_);
  auto it = computed_.find(key);
  if (it == computed_.end() || it->second.checkpoint_written != written) return std::nullopt;
  return it->second.json;
}

absl::StatusOr<std::string> DashboardFigures::Get(const std::string& run_dir, const std::string& figure) {
  if (figure != "trajectories" && figure != "uncertainty") {
    return absl::InvalidArgumentError(fmt::format("no figure '{}': trajectories or uncertainty", figure));
  }
  const std::string checkpoint = RunFiles(run_dir).Checkpoint();
  std::error_code error;
  const fs::file_time_type written = fs::last_write_time(checkpoint, error);
  if (error) return absl::NotFoundError(fmt::format("no checkpoint in {} yet", run_dir));
  const Key key{run_dir, figure};
  if (std::optional<std::string> cached = Cached(key, written)) return *cached;
  absl::MutexLock one_at_a_time(&computing_);
  if (std::optional<std::string> cached = Cached(key, written)) return *cached;  // computed while this one waited
  absl::StatusOr<std::string> json = compute_(checkpoint, figure);
  if (!json.ok()) return json.status();
  absl::MutexLock lock(&mu_);
  computed_[key] = {written, *json};
  return *json;
}

}  // namespace desac::job
