#include "job/run_files.h"

#include <filesystem>
#include <utility>
#include <vector>

#include "fmt/format.h"
#include "learner/learner.h"
#include "nlohmann/json.hpp"

namespace desac::job {

absl::Status RunFiles::CreateForNewRun() const {
  if (std::filesystem::exists(Checkpoint())) {
    return absl::FailedPreconditionError(fmt::format(
        "'{}' already holds a run ({}); continue it with --resume {} (or --resume-if-exists), or choose "
        "another --out",
        dir_, Checkpoint(), dir_));
  }
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  if (ec) return absl::UnavailableError(fmt::format("cannot create output directory '{}': {}", dir_, ec.message()));
  return absl::OkStatus();
}

absl::StatusOr<TrainOptions> RunFiles::ReadCheckpointExtra(nlohmann::json* extra) const {
  absl::StatusOr<std::string> text = learner::Learner::ReadExtra(Checkpoint());
  if (!text.ok()) return text.status();
  *extra = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (!extra->is_object() || !extra->contains("train_options")) {
    return absl::InvalidArgumentError(fmt::format("'{}' holds no train options", Checkpoint()));
  }
  TrainOptions saved;
  if (auto s = FromJson(extra->at("train_options"), &saved); !s.ok()) return s;
  return saved;
}

absl::Status RunFiles::TruncateMetrics(int64_t updates) const {
  const std::string path = Metrics(), tmp = path + ".tmp";
  std::ifstream in(path);
  if (!in) return absl::OkStatus();  // no rows yet
  std::ofstream out(tmp, std::ios::trunc);
  for (std::string line; std::getline(in, line);) {
    const nlohmann::json row = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (row.is_object() && row.value("update", int64_t{0}) <= updates) out << line << "\n";
  }
  out.close();
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (!out || ec) return absl::UnavailableError(fmt::format("cannot rewrite '{}'", path));
  return absl::OkStatus();
}

absl::StatusOr<std::ofstream> RunFiles::OpenMetrics() const {
  std::ofstream metrics(Metrics(), std::ios::app);
  if (!metrics) return absl::UnavailableError(fmt::format("cannot write '{}'", Metrics()));
  return metrics;
}

absl::Status RunFiles::CopyCheckpointToBest() const {
  const std::string tmp = Best() + ".tmp";
  std::error_code ec;
  std::filesystem::copy_file(Checkpoint(), tmp, std::filesystem::copy_options::overwrite_existing, ec);
  if (!ec) std::filesystem::rename(tmp, Best(), ec);
  if (ec) return absl::UnavailableError(fmt::format("cannot write '{}': {}", Best(), ec.message()));
  return absl::OkStatus();
}

absl::Status RunFiles::WriteFinalEvaluation(const eval::EvalOptions& options, int64_t update,
                                            const eval::EvalResult& last, const PeriodicEval* best,
                                            const eval::EvalResult* best_result) const {
  nlohmann::json j = eval::EvalResultToJson(last);
  j["checkpoint"] = Checkpoint();
  j["update"] = update;
  j["detection_scale"] = options.env.detection_scale;
  j["seed"] = options.seed;
  std::vector<std::pair<std::string, eval::EvalResult>> columns = {{fmt::format("last (update {})", update), last}};
  if (best != nullptr && best_result != nullptr) {
    nlohmann::json b = eval::EvalResultToJson(*best_result);
    b["checkpoint"] = Best();
    b["update"] = best->update;
    b["periodic_eval"] = PeriodicEvalToJson(*best);
    j["best"] = b;
    columns.emplace_back(fmt::format("best.pt (update {})", best->update), *best_result);
  }
  std::ofstream json(dir_ + "/eval.json"), markdown(dir_ + "/eval.md");
  json << j.dump(2) << "\n";
  markdown << eval::EvalResultToMarkdown(columns) << "\n";
  if (!json || !markdown) return absl::UnavailableError(fmt::format("cannot write '{}/eval.json'", dir_));
  return absl::OkStatus();
}

}  // namespace desac::job
