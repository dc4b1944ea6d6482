#include "job/run_state.h"

#include "common/option_table.h"
#include "fmt/format.h"
#include "learner/learner.h"
#include "model/checkpoint_format.h"
#include "nlohmann/json.hpp"

namespace desac::job {
namespace {

namespace key = model::checkpoint;

// The plain fields, through the option table's conversions.
template <typename F>
void ForEachCounter(RunState& s, F&& f) {
  f(common::OptionInfo{key::kExtraEnvSteps}, s.env_steps);
  f(common::OptionInfo{key::kExtraEpisodes}, s.episodes);
  f(common::OptionInfo{key::kExtraSeconds}, s.seconds);
}

absl::StatusOr<std::vector<env::EpisodeRecord>> EpisodesFromJson(const nlohmann::json& rows) {
  if (!rows.is_array()) return absl::InvalidArgumentError("must be an array");
  std::vector<env::EpisodeRecord> out;
  for (const nlohmann::json& row : rows) {
    env::EpisodeRecord e;
    int outcome = 0;
    if (!row.is_array() || row.size() != 3 || !common::AssignOption(row[0], "a return", e.episode_return).ok() ||
        !common::AssignOption(row[1], "a length", e.length).ok() ||
        !common::AssignOption(row[2], "an outcome", outcome).ok() || outcome < 0 ||
        outcome > static_cast<int>(env::Outcome::kTimeout)) {
      return absl::InvalidArgumentError(fmt::format("holds {}, not [return, length, outcome]", row.dump()));
    }
    e.outcome = static_cast<env::Outcome>(outcome);
    out.push_back(e);
  }
  return out;
}

}  // namespace

std::string RunStateToJson(const RunState& state) {
  RunState s = state;
  nlohmann::json j = {{key::kExtraFormatVersion, kRunStateVersion}, {key::kExtraTrainOptions, s.options}};
  ForEachCounter(s, [&](const common::OptionInfo& info, auto&& field) { j[info.key] = field; });
  nlohmann::json rows = nlohmann::json::array();
  for (const env::EpisodeRecord& e : s.recent_episodes) {
    rows.push_back({e.episode_return, e.length, static_cast<int>(e.outcome)});
  }
  j[key::kExtraRecentEpisodes] = rows;
  if (s.best_eval) j[key::kExtraBestEval] = PeriodicEvalToJson(*s.best_eval);
  return j.dump();
}

absl::StatusOr<RunState> RunStateFromJson(const std::string& text, const std::string& checkpoint) {
  const auto refuse = [&](const std::string& why) {
    return absl::InvalidArgumentError(fmt::format("checkpoint '{}': its run state {}", checkpoint, why));
  };
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return refuse("is not a JSON object");
  RunState s;
  int version = 1;
  if (j.contains(key::kExtraFormatVersion)) {
    if (auto st = common::AssignOption(j[key::kExtraFormatVersion], key::kExtraFormatVersion, version); !st.ok()) {
      return refuse(std::string(st.message()));
    }
  }
  if (version > kRunStateVersion) {
    return refuse(
        fmt::format("has format version {}, newer than this build's {}: use a newer desac", version, kRunStateVersion));
  }
  if (!j.contains(key::kExtraTrainOptions)) return refuse(fmt::format("has no {}", key::kExtraTrainOptions));
  if (auto st = FromJson(j[key::kExtraTrainOptions], &s.options); !st.ok()) return refuse(std::string(st.message()));
  absl::Status counters;
  ForEachCounter(s, [&](const common::OptionInfo& info, auto&& field) {
    if (!counters.ok()) return;
    if (!j.contains(info.key)) {
      counters = absl::InvalidArgumentError(fmt::format("has no {}", info.key));
    } else {
      counters = common::AssignOption(j[info.key], info.key, field);
    }
  });
  if (!counters.ok()) return refuse(std::string(counters.message()));
  // Checkpoints from before the window was kept resume with an empty one.
  if (j.contains(key::kExtraRecentEpisodes)) {
    absl::StatusOr<std::vector<env::EpisodeRecord>> episodes = EpisodesFromJson(j[key::kExtraRecentEpisodes]);
    if (!episodes.ok()) {
      return refuse(fmt::format("{} {}", key::kExtraRecentEpisodes, std::string(episodes.status().message())));
    }
    s.recent_episodes = std::move(*episodes);
  }
  if (j.contains(key::kExtraBestEval)) {
    absl::StatusOr<PeriodicEval> best = PeriodicEvalFromJson(j[key::kExtraBestEval]);
    if (!best.ok()) return refuse(fmt::format("{}: {}", key::kExtraBestEval, std::string(best.status().message())));
    s.best_eval = *best;
  }
  return s;
}

absl::StatusOr<RunState> ReadRunState(const std::string& checkpoint) {
  absl::StatusOr<std::string> text = learner::Learner::ReadExtra(checkpoint);
  if (!text.ok()) return text.status();
  return RunStateFromJson(*text, checkpoint);
}

}  // namespace desac::job
