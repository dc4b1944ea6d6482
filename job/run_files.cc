#include "job/run_files.h"

#include <ctime>
#include <filesystem>
#include <thread>
#include <utility>
#include <vector>

#include "common/build_info.h"
#include "common/durable_file.h"
#include "fmt/format.h"
#include "learner/learner.h"
#include "model/agent.h"
#include "model/checkpoint_format.h"
#include "model/iqn_head.h"
#include "nlohmann/json.hpp"
#include "replay/checkpoint.h"

namespace desac::job {

std::string RunFiles::ReplaySnapshot() const { return replay::ReplayCheckpointPath(dir_); }

absl::Status RunFiles::SaveReplay(const replay::ReplayBuffer& buffer) const {
  return common::WriteFileDurably(ReplaySnapshot(), buffer.Snapshot());
}

absl::StatusOr<bool> RunFiles::RestoreReplay(replay::ReplayBuffer* buffer) const {
  absl::StatusOr<bool> restored = replay::RestoreFromFile(buffer, ReplaySnapshot());
  if (restored.status().code() == absl::StatusCode::kInvalidArgument) {
    return absl::InvalidArgumentError(
        fmt::format("{}; remove it to resume with an empty replay", std::string(restored.status().message())));
  }
  return restored;
}

absl::Status RunFiles::CreateForNewRun() const {
  if (std::filesystem::exists(Checkpoint())) {
    return absl::FailedPreconditionError(
        fmt::format("'{}' already holds a run ({}); continue it with --resume {} (or --resume-if-exists), or choose "
                    "another --out",
                    dir_, Checkpoint(), dir_));
  }
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  if (ec) return absl::UnavailableError(fmt::format("cannot create output directory '{}': {}", dir_, ec.message()));
  return absl::OkStatus();
}

absl::StatusOr<env::EnvOptions> TrainedEnvOptions(const std::string& checkpoint) {
  absl::StatusOr<std::string> text = learner::Learner::ReadExtra(checkpoint);
  if (!text.ok()) return text.status();
  const nlohmann::json extra = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (extra.is_object() && !extra.contains(model::checkpoint::kExtraTrainOptions)) return env::EnvOptions{};
  absl::StatusOr<RunState> state = RunStateFromJson(*text, checkpoint);
  if (!state.ok()) return state.status();
  return state->options.env;
}

absl::StatusOr<env::RadarEnvOptions> TrainedRadar(const std::string& checkpoint) {
  absl::StatusOr<env::EnvOptions> trained = TrainedEnvOptions(checkpoint);
  if (!trained.ok()) return trained.status();
  if (!env::IsRadar(*trained)) {
    return absl::InvalidArgumentError(fmt::format(
        "'{}' was trained in env {}: trajectories and uncertainty maps are the radar's", checkpoint, trained->name));
  }
  return trained->radar;
}

absl::Status RunFiles::TruncateMetrics(int64_t updates) const {
  std::ifstream in(Metrics());
  if (!in) return absl::OkStatus();  // no rows yet
  std::string kept;
  for (std::string line; std::getline(in, line);) {
    const nlohmann::json row = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (row.is_object() && row.value("update", int64_t{0}) <= updates) kept += line + "\n";
  }
  return common::WriteFileDurably(Metrics(), kept);
}

absl::Status RunFiles::RecordPublishedVersion(int64_t version) const {
  return common::WriteFileAtomically(PublishedVersionFile(), fmt::format("{}\n", version));
}

std::optional<int64_t> RunFiles::PublishedVersion() const {
  std::ifstream in(PublishedVersionFile());
  int64_t version = 0;
  if (!(in >> version)) return std::nullopt;
  return version;
}

int RunFiles::RemoveStaleTemporaries() const { return common::RemoveStaleTemporaries(dir_); }

absl::StatusOr<std::ofstream> RunFiles::OpenMetrics() const {
  std::ofstream metrics(Metrics(), std::ios::app);
  if (!metrics) return absl::UnavailableError(fmt::format("cannot write '{}'", Metrics()));
  return metrics;
}

namespace {

std::string CpuModel() {
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.rfind("model name", 0) == 0 && line.find(':') != std::string::npos) {
      return line.substr(line.find(':') + 2);
    }
  }
  return "unknown";
}

std::string UtcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

}  // namespace

absl::Status RunFiles::WriteConfig(const TrainOptions& options, int64_t from_update) const {
  nlohmann::json provenance = nlohmann::json::array();
  if (absl::StatusOr<std::string> old = common::ReadWholeFile(Config()); old.ok()) {
    const nlohmann::json j = nlohmann::json::parse(*old, nullptr, /*allow_exceptions=*/false);
    if (j.is_object() && j.contains("provenance") && j["provenance"].is_array()) provenance = j["provenance"];
  }
  const common::BuildInfo& build = common::Build();
  provenance.push_back({{"commit", build.commit},
                        {"dirty", build.dirty < 0 ? nlohmann::json(nullptr) : nlohmann::json(build.dirty == 1)},
                        {"compiler", build.compiler},
                        {"isa", model::KernelIsaName(model::BestKernelIsa())},
                        {"cpu", CpuModel()},
                        {"hardware_threads", std::thread::hardware_concurrency()},
                        {"torch_threads", model::TorchThreads()},
                        {"from_update", from_update},
                        {"started", UtcNow()}});
  nlohmann::json j = options;
  j["provenance"] = std::move(provenance);
  return common::WriteFileDurably(Config(), j.dump(2) + "\n");
}

std::string RunFiles::KeptCheckpoint(int64_t update) const {
  return fmt::format("{}/checkpoints/update-{:09}.pt", dir_, update);
}

absl::Status RunFiles::KeepCheckpoint(int64_t update) const {
  std::error_code error;
  std::filesystem::create_directories(dir_ + "/checkpoints", error);
  if (error) return absl::UnavailableError(fmt::format("cannot create '{}/checkpoints': {}", dir_, error.message()));
  return common::CopyFileDurably(Checkpoint(), KeptCheckpoint(update));
}

absl::Status RunFiles::CopyCheckpointToBest() const { return common::CopyFileDurably(Checkpoint(), Best()); }

absl::Status RunFiles::WriteFinalEvaluation(const eval::EvalOptions& options, int64_t update,
                                            const eval::EvalResult& last, const PeriodicEval* best,
                                            const eval::EvalResult* best_result) const {
  nlohmann::json j = eval::EvalResultToJson(last);
  j["checkpoint"] = Checkpoint();
  j["update"] = update;
  j["env"] = options.env.name;
  if (env::IsRadar(options.env)) j["detection_scale"] = options.env.radar.detection_scale;
  j["seed"] = options.seed;
  std::vector<std::pair<std::string, eval::EvalResult>> columns = {{fmt::format("last (update {})", update), last}};
  if (best != nullptr) {
    nlohmann::json b = best_result != nullptr ? eval::EvalResultToJson(*best_result) : nlohmann::json::object();
    b["checkpoint"] = Best();
    b["update"] = best->update;
    b["periodic_eval"] = PeriodicEvalToJson(*best);
    j["best"] = b;
    if (best_result != nullptr) columns.emplace_back(fmt::format("best.pt (update {})", best->update), *best_result);
  }
  if (auto s = common::WriteFileDurably(dir_ + "/eval.json", j.dump(2) + "\n"); !s.ok()) return s;
  return common::WriteFileDurably(dir_ + "/eval.md", eval::EvalResultToMarkdown(columns) + "\n");
}

}  // namespace desac::job
