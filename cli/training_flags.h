// The flags `desac train` and `desac learner` share: algorithm, preset,
// config file, budget, curriculum and hyperparameters, and the progress line.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "cli/option_flags.h"
#include "job/trainer.h"

namespace desac::cli {

// The run's meta flags, and every option flag of the train and learner
// option tables (job/train_options.h, learner/learner_options.h) as given.
struct TrainingFlags {
  std::string preset;    // empty: the environment's default (job::DefaultPreset)
  std::string env_spec;  // --env-spec FILE (desac learner): an environment from a spec file
  std::string config;
  std::string out;
  std::string resume;
  bool resume_if_exists = false;
  bool print_config = false;
  GivenFlags options;
};

// Registers the meta flags and the tables' flags on `app` (`embedded`: also
// those only `desac train` has) and --env-spec; every option flag but
// --threads excludes --resume.
void AddTrainingFlags(CLI::App* app, TrainingFlags* flags, bool embedded);
// --resume-if-exists: where --out holds a checkpoint, the run continues as if
// --resume OUT had been given (the run's own options win over the flags).
TrainingFlags ResolveResume(const TrainingFlags& flags);
// Preset (--preset, else the default of the --env or --env-spec environment), then --config,
// then the flags given on the command line. InvalidArgument naming the flag
// or file that is wrong, or the preset when it trains another environment.
absl::StatusOr<job::TrainOptions> BuildTrainOptions(const TrainingFlags& flags);
// The options to hand Trainer::Create: for a new run BuildTrainOptions with
// `customize` applied, validated; with --resume only the thread count (the
// checkpoint's options win).
absl::StatusOr<job::TrainOptions> RunOptions(const TrainingFlags& flags,
                                             const std::function<void(job::TrainOptions*)>& customize);
// runs/ALGO-PRESET-seedS unless --out or --resume says otherwise.
std::string OutputDirectory(const TrainingFlags& flags, const job::TrainOptions& options);
// What a run trains, for its first log line: "desac on radar, preset paper, 1000000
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
