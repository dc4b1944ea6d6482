// The curriculum of the paper: the radar's detection scale as a function of
// the learner's update count (1 -> 4 -> 9 at 200k / 400k updates by default).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/env_spec.h"

namespace desac::env {

struct CurriculumStage {
  int64_t first_update = 0;      // the stage applies from this update count on
  float detection_scale = 9.0f;  // sigma2 of ENV.md
};

// An immutable, validated list of stages. Thread-safe (const).
class Curriculum {
 public:
  // ENV.md's default: 1 from update 0, 4 from 200,000, 9 from 400,000.
  Curriculum();

  // InvalidArgument unless the first stage starts at 0, starts strictly
  // increase and every scale is finite and > 0.
  static absl::StatusOr<Curriculum> Create(std::vector<CurriculumStage> stages);
  // For an environment without a detection scale: one stage of scale 0 that
  // sets no parameter.
  static Curriculum None();
  // Parses "SCALE@FIRST_UPDATE,..." such as "1@0,4@200000,9@400000"; a lone
  // "9" is a one-stage curriculum; "none" is None().
  static absl::StatusOr<Curriculum> Parse(std::string_view text);
  // The form Parse() reads.
  std::string ToString() const;

  // Index of the stage in force after `updates` updates (0-based).
  int StageAt(int64_t updates) const;
  float ScaleAt(int64_t updates) const { return stages_[StageAt(updates)].detection_scale; }
  // The radar's parameters in force after `updates` updates (none for None()).
  EnvParameters ParametersAt(int64_t updates) const;
  bool is_none() const { return stages_.front().detection_scale == 0.0f; }
  const std::vector<CurriculumStage>& stages() const { return stages_; }

 private:
  explicit Curriculum(std::vector<CurriculumStage> stages) : stages_(std::move(stages)) {}

  std::vector<CurriculumStage> stages_;
};

}  // namespace desac::env
