// Evaluations during training (TrainOptions::eval_every), the criterion that
// picks best.pt from them, and their JSON (metrics rows, the checkpoint's
// "best_eval", eval.json).
#pragma once

#include <cstdint>

#include "absl/status/statusor.h"
#include "eval/evaluation.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::job {

// Evaluation seeds: run seed + offset, apart from each other and from the
// actors' EnvSeed(seed, id, ...).
inline constexpr uint64_t kFinalEvalSeedOffset = 1'000'000;
inline constexpr uint64_t kPeriodicEvalSeedOffset = 2'000'000;

struct PeriodicEval {
  int64_t update = 0;
  int curriculum_stage = 0;
  float detection_scale = 0;
  int64_t episodes = 0, detected = 0;
  double detection_rate = 0, detection_upper95 = 0;  // the Wilson interval's upper end
  double return_mean = 0, target_rate = 0, timeout_rate = 0;
  double seconds = 0;  // wall-clock it took
  bool best = false;   // it became best.pt (in metrics rows only)
};

// The criterion of best.pt: only evaluations in the curriculum's last stage
// count (the policy has met the final radar); among them the lowest upper 95%
// Wilson bound of the detection probability wins, ties by the higher mean
// return, then the earlier update. Whether `candidate` beats `best`
// (`best` absent: the first evaluation of the last stage wins).
bool BetterEvaluation(const PeriodicEval& candidate, const PeriodicEval* best, int last_stage);

// The evaluation of the checkpoint at `update` (seconds and best not set).
PeriodicEval Summarize(const eval::EvalResult& result, int64_t update, int curriculum_stage, float detection_scale);

// Every field but `best`.
nlohmann::json PeriodicEvalToJson(const PeriodicEval& e);
// InvalidArgument naming the missing or mistyped field.
absl::StatusOr<PeriodicEval> PeriodicEvalFromJson(const nlohmann::json& j);
// Its metrics.jsonl row: every field, "kind": "eval" and "best".
nlohmann::json PeriodicEvalRow(const PeriodicEval& e);

}  // namespace desac::job
