#include "eval/figures.h"

#include <cmath>

#include "fmt/format.h"
#include "model/agent.h"

namespace desac::eval {

absl::StatusOr<std::vector<std::vector<std::pair<float, float>>>> PolicyPaths(
    const std::string& checkpoint, const std::vector<double>& headings_degrees, const env::RadarEnvOptions& env) {
  absl::StatusOr<std::unique_ptr<model::Agent>> agent = model::Agent::Load(checkpoint, 1);
  if (!agent.ok()) return agent.status();
  std::vector<std::vector<std::pair<float, float>>> paths;
  for (size_t h = 0; h < headings_degrees.size(); ++h) {
    env::RadarEnvOptions options = env;
    options.start_heading = env::WrapAngle(headings_degrees[h] * M_PI / 180.0);
    absl::StatusOr<env::RadarEnv> radar = env::RadarEnv::Create(options, env::EnvSeed(1, 0, h));
    if (!radar.ok()) return radar.status();
    env::Observation obs = radar->Reset();
    std::vector<std::pair<float, float>> path = {{radar->x(), radar->y()}};
    env::StepResult step;
    do {
      float action;
      (*agent)->Act(obs.data(), 1, /*deterministic=*/true, &action);
      step = radar->Step(action);
      obs = step.observation;
      path.emplace_back(radar->x(), radar->y());
    } while (!step.done());
    paths.push_back(std::move(path));
  }
  return paths;
}

absl::StatusOr<UncertaintyGrid> UncertaintyMap(const std::string& checkpoint, float x_min, float x_max, int nx,
                                               float y_min, float y_max, int ny, float heading,
                                               const env::RadarEnvOptions& env) {
  if (nx < 2 || ny < 2) return absl::InvalidArgumentError("uncertainty map: need at least 2x2 points");
  absl::StatusOr<std::unique_ptr<model::Agent>> agent = model::Agent::Load(checkpoint, 1);
  if (!agent.ok()) return agent.status();
  if (!(*agent)->has_uncertainty()) {
    return absl::FailedPreconditionError(
        fmt::format("'{}' has no quantile critics (a SAC checkpoint?): no uncertainty map", checkpoint));
  }
  UncertaintyGrid grid;
  for (int i = 0; i < nx; ++i) grid.xs.push_back(x_min + (x_max - x_min) * i / (nx - 1));
  for (int j = 0; j < ny; ++j) grid.ys.push_back(y_min + (y_max - y_min) * j / (ny - 1));
  const int64_t n = static_cast<int64_t>(nx) * ny;
  std::vector<float> obs(n * env::kRadarObservationSize), actions(n);
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      env::WriteRadarObservation(env, grid.xs[i], grid.ys[j], heading,
                                 &obs[(static_cast<int64_t>(j) * nx + i) * env::kRadarObservationSize]);
    }
  }
  (*agent)->Act(obs.data(), n, /*deterministic=*/true, actions.data());
  grid.epistemic.resize(n);
  grid.aleatoric.resize(n);
  if (auto st = (*agent)->Uncertainty(obs.data(), actions.data(), n, grid.epistemic.data(), grid.aleatoric.data());
      !st.ok()) {
    return st;
  }
  return grid;
}

}  // namespace desac::eval
