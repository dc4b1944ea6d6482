// The learner: one SAC or DESAC update of ALGORITHM.md per batch, with the
// critics sharded over worker threads, checkpoints, and the policy's weights
// for actors. Torch stays inside (learner.cc).
//
// Not thread-safe: one thread drives a Learner; it uses its own worker threads.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "learner/learner_options.h"
#include "model/weights.h"
#include "replay/transitions.h"

namespace desac::learner {

// What one update reports (ALGORITHM.md "What an update reports").
struct UpdateReport {
  int64_t update = 0;  // updates done, this one included
  double critic_loss = 0, actor_loss = 0, alpha = 0;
  double epistemic_mean = 0, aleatoric_mean = 0;  // 0 for SAC
  double q_mean = 0, log_pi_mean = 0;
  double seconds = 0;
};

// For tests: the random draws and intermediate results of one update, so that
// a test can recompute steps 4 and 6 from the networks with its own formulas.
// Row-major copies; DESAC's taus and targets are [B, K] / [B, K'], SAC's target [B].
struct UpdateProbe {
  double alpha = 0;                              // the alpha the update used
  std::vector<float> next_actions, next_log_pi;  // a' [B, A], log pi' [B] (steps 1, full updates)
  std::vector<float> target_taus;                // tau' [B, K'] (DESAC)
  std::vector<float> target;                     // y
  std::vector<float> actor_noise;                // eps of a^ = tanh(mu + std eps) [B, A]
  std::vector<float> actor_taus;                 // the taus the critics saw in step 6, beta tau^ (DESAC)
  std::vector<float> actor_gradient;             // dL_actor / d(actor parameters), flattened
};

// Which steps of ALGORITHM.md an update runs.
enum class UpdateScope {
  kFull,       // steps 1-8
  kActorOnly,  // steps 6-7 against the current critics, which stay as they are
};

class Learner {
 public:
  ~Learner();

  // Builds the networks from options.seed. InvalidArgument if options fail Validate().
  static absl::StatusOr<std::unique_ptr<Learner>> Create(const LearnerOptions& options);
  // Restores everything a checkpoint holds (weights, targets, optimisers,
  // alpha, update count). The file's options win, except the thread counts,
  // which come from `threads` (its workers field), and the critic's implementation
  // (reference_critic). InvalidArgument for a file that is not a checkpoint
  // or holds a non-finite weight.
  static absl::StatusOr<std::unique_ptr<Learner>> Load(const std::string& path, const LearnerOptions& threads);

  // One update from batch_size transitions. InvalidArgument for a batch of the
  // wrong size or shape, or one that fails replay::ValidateTransitions;
  // Internal if torch fails. DataLoss, naming what, if a value the update
  // computes is not finite: a target, a critic's loss or gradient (no weight
  // changes), or the actor's loss or gradient (the critics' step stays, the
  // rest is skipped). updates() counts only updates that ran, so no weight
  // ever becomes non-finite through an update.
  absl::StatusOr<UpdateReport> Update(const replay::Transitions& batch, UpdateScope scope = UpdateScope::kFull,
                                      UpdateProbe* probe = nullptr);

  // Writes a checkpoint durably (common::WriteFileDurably: the old file stays
  // whole until the new one is on the device), with `extra_json` (the
  // caller's counters and options) stored beside it. Unavailable if the file
  // cannot be written (a full disk), FailedPrecondition if a weight is not
  // finite; either way the old file is untouched.
  absl::Status Save(const std::string& path, const std::string& extra_json) const;
  // The extra JSON of a checkpoint file, without loading the networks.
  static absl::StatusOr<std::string> ReadExtra(const std::string& path);

  // The actor's weights, versioned by policy_version().
  model::WeightsSnapshot PolicyWeights() const;
  // The update count plus a base that a checkpoint keeps: equal to updates()
  // in a run that never went back, and above every version published before
  // a restart from an older checkpoint, so that versions only ever grow.
  int64_t policy_version() const;
  // From now on policy_version() > `published` (a version published before a
  // crash lost the updates that made it).
  void RaiseVersionsAbove(int64_t published);
  int64_t updates() const;
  double alpha() const;
  const LearnerOptions& options() const;
  int workers() const;

  // For tests: every parameter of the actor, or of critic i (online or target), flattened.
  std::vector<float> ActorParameters() const;
  std::vector<float> CriticParameters(int i, bool target) const;

 private:
  struct Impl;
  explicit Learner(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::learner
