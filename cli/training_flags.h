// The flags `desac train` and `desac learner` share: algorithm, preset,
// config file, budget, curriculum and hyperparameters, and the progress line.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "cli/radar_flags.h"
#include "job/trainer.h"

namespace desac::cli {

struct TrainingFlags {
  std::string algo = "desac";
  std::string preset = "fast";
  std::string config;
  std::string out;
  std::string resume;
  bool resume_if_exists = false;
  bool print_config = false;
  std::string curriculum;
  uint64_t seed = 1;
  int64_t updates = 0;
  int critics = 2;
  int threads = 0;
  int64_t eval_episodes = 1000;
  int64_t eval_every = 0;
  int64_t push_every = 100;
  double beta = 0.7, epistemic_weight = 0, aleatoric_weight = 0;
  std::string intrinsic_at = "next";
  bool mask_intrinsic_on_terminal = false;
  RadarFlags radar;
};

// Registers the shared flags on `app`; every one but --threads excludes --resume.
void AddTrainingFlags(CLI::App* app, TrainingFlags* flags);
// --resume-if-exists: where --out holds a checkpoint, the run continues as if
// --resume OUT had been given (the run's own options win over the flags).
TrainingFlags ResolveResume(const TrainingFlags& flags);
// Preset, then --config, then the flags given on the command line.
// InvalidArgument naming the flag or file that is wrong.
absl::StatusOr<job::TrainOptions> BuildTrainOptions(const TrainingFlags& flags, const CLI::App& app);
// The options to hand Trainer::Create: for a new run BuildTrainOptions with
// `customize` applied, validated; with --resume only the thread count (the
// checkpoint's options win).
absl::StatusOr<job::TrainOptions> RunOptions(const TrainingFlags& flags, const CLI::App& app,
                                             const std::function<void(job::TrainOptions*)>& customize);
// runs/ALGO-PRESET-seedS unless --out or --resume says otherwise.
std::string OutputDirectory(const TrainingFlags& flags, const job::TrainOptions& options);
// What a run trains, for its first log line: "desac preset paper, 1000000
// updates, 2 critics (fused kernels avx2), curriculum ..., seed 1".
std::string RunSummary(const job::TrainOptions& options);
// --print-config: `options` as a --config file on stdout.
void PrintConfig(const job::TrainOptions& options);
// The progress line's text: updates, rates, ETA, the last 100 episodes' mean
// return and detection rate ("-" before any episode has ended), the update's
// statistics and the detection scale.
std::string ProgressLine(const job::TrainProgress& progress);
// ProgressLine on stdout.
void PrintProgress(const job::TrainProgress& progress);
// One line per periodic evaluation on stdout.
void PrintEvaluation(const job::PeriodicEval& eval);

}  // namespace desac::cli
