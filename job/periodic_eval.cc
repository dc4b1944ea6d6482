#include "job/periodic_eval.h"

#include <string>
#include <type_traits>

#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::job {
namespace {

template <typename Eval, typename F>
void ForEachPeriodicEvalField(Eval& e, F&& f) {
  f("update", e.update);
  f("curriculum_stage", e.curriculum_stage);
  f("detection_scale", e.detection_scale);
  f("episodes", e.episodes);
  f("detected", e.detected);
  f("detection_rate", e.detection_rate);
  f("detection_upper95", e.detection_upper95);
  f("return_mean", e.return_mean);
  f("target_rate", e.target_rate);
  f("timeout_rate", e.timeout_rate);
  f("seconds", e.seconds);
}

}  // namespace

bool BetterEvaluation(const PeriodicEval& candidate, const PeriodicEval* best, int last_stage) {
  if (candidate.curriculum_stage != last_stage) return false;
  if (best == nullptr) return true;
  if (candidate.detection_upper95 != best->detection_upper95) {
    return candidate.detection_upper95 < best->detection_upper95;
  }
  return candidate.return_mean > best->return_mean;
}

PeriodicEval Summarize(const eval::EvalResult& result, int64_t update, int curriculum_stage, float detection_scale) {
  PeriodicEval e;
  e.update = update;
  e.curriculum_stage = curriculum_stage;
  e.detection_scale = detection_scale;
  e.episodes = result.stats.episodes;
  e.detected = result.stats.detected;
  e.detection_rate = result.stats.detection_rate();
  e.detection_upper95 = result.detection_ci95.second;
  e.return_mean = result.stats.returns.mean;
  e.target_rate = result.stats.target_rate();
  e.timeout_rate = result.stats.timeout_rate();
  return e;
}

nlohmann::json PeriodicEvalRow(const PeriodicEval& e) {
  nlohmann::json row = PeriodicEvalToJson(e);
  row["kind"] = "eval";
  row["best"] = e.best;
  return row;
}

nlohmann::json PeriodicEvalToJson(const PeriodicEval& e) {
  nlohmann::json j = nlohmann::json::object();
  ForEachPeriodicEvalField(e, [&](const char* name, const auto& field) { j[name] = field; });
  return j;
}

absl::StatusOr<PeriodicEval> PeriodicEvalFromJson(const nlohmann::json& j) {
  PeriodicEval e;
  std::string missing;
  ForEachPeriodicEvalField(e, [&](const char* name, auto& field) {
    if (!missing.empty()) return;
    if (!j.is_object() || !j.contains(name) || !j.at(name).is_number()) {
      missing = name;
      return;
    }
    field = j.at(name).get<std::decay_t<decltype(field)>>();
  });
  if (!missing.empty()) {
    return absl::InvalidArgumentError(fmt::format("periodic evaluation without a number '{}'", missing));
  }
  return e;
}

}  // namespace desac::job
