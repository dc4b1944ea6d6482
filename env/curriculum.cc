#include "env/curriculum.h"

#include <charconv>
#include <cmath>

#include "env/radar_env.h"
#include "fmt/format.h"

namespace desac::env {
namespace {

template <typename T>
bool ParseNumber(std::string_view text, T* value) {
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, *value);
  return ec == std::errc() && ptr == end && !text.empty();
}

}  // namespace

Curriculum::Curriculum() : stages_{{0, 1.0f}, {200'000, 4.0f}, {400'000, 9.0f}} {}

absl::StatusOr<Curriculum> Curriculum::Create(std::vector<CurriculumStage> stages) {
  if (stages.empty()) return absl::InvalidArgumentError("curriculum: needs at least one stage");
  if (stages.front().first_update != 0) {
    return absl::InvalidArgumentError(
        fmt::format("curriculum: the first stage must start at update 0, not {}", stages.front().first_update));
  }
  for (size_t i = 0; i < stages.size(); ++i) {
    const float scale = stages[i].detection_scale;
    if (!std::isfinite(scale) || scale <= 0.0f) {
      return absl::InvalidArgumentError(
          fmt::format("curriculum: stage {} has detection scale {}, must be > 0", i, scale));
    }
    if (i > 0 && stages[i].first_update <= stages[i - 1].first_update) {
      return absl::InvalidArgumentError(fmt::format("curriculum: stage {} starts at update {}, not after stage {} ({})",
                                                    i, stages[i].first_update, i - 1, stages[i - 1].first_update));
    }
  }
  return Curriculum(std::move(stages));
}

Curriculum Curriculum::None() { return Curriculum({{0, 0.0f}}); }

absl::StatusOr<Curriculum> Curriculum::Parse(std::string_view text) {
  if (text == "none") return None();
  std::vector<CurriculumStage> stages;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = std::min(text.find(',', start), text.size());
    const std::string_view item = text.substr(start, comma - start);
    const size_t at = item.find('@');
    CurriculumStage stage;
    bool ok = ParseNumber(item.substr(0, at), &stage.detection_scale);
    if (ok && at != std::string_view::npos) ok = ParseNumber(item.substr(at + 1), &stage.first_update);
    if (!ok) {
      return absl::InvalidArgumentError(fmt::format(
          "curriculum: cannot read '{}' in '{}': expected SCALE@FIRST_UPDATE, e.g. 1@0,4@200000", item, text));
    }
    stages.push_back(stage);
    start = comma + 1;
  }
  return Create(std::move(stages));
}

std::string Curriculum::ToString() const {
  if (is_none()) return "none";
  std::string out;
  for (const CurriculumStage& s : stages_) {
    out += fmt::format("{}{}@{}", out.empty() ? "" : ",", s.detection_scale, s.first_update);
  }
  return out;
}

int Curriculum::StageAt(int64_t updates) const {
  int stage = 0;
  while (stage + 1 < static_cast<int>(stages_.size()) && updates >= stages_[stage + 1].first_update) {
    ++stage;
  }
  return stage;
}

EnvParameters Curriculum::ParametersAt(int64_t updates) const {
  if (is_none()) return {};
  return {{kDetectionScaleParameter, ScaleAt(updates)}};
}

}  // namespace desac::env
