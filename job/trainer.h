// A training job: the learner loop with the curriculum, metrics, checkpoints
// and evaluations under its output directory. Embedded (`desac train`): actor
// threads run actor::Run on the job's PolicyBoard and in-process replay buffer.
// Distributed (`desac learner`): batches come from a remote BatchSource, the
// policy goes out through board() and actors report with ReportEpisodes().
// Evaluations fly in process, except for an environment only actors can step
// (one from a spec file): the learner then publishes the policy with an
// evaluation request, waits for an actor's ReportEvaluation (training
// paused, as in process) and goes on without it after eval_wait_seconds.
//
// Thread-safe: Stop(), Status(), ReportEpisodes(), ReportEvaluation() and board() may be used from
// any thread while Run() runs.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "env/rollout.h"
#include "job/periodic_eval.h"
#include "job/policy_board.h"
#include "job/train_options.h"
#include "job/train_status.h"
#include "replay/batch_source.h"

namespace desac::job {

class Trainer {
 public:
  ~Trainer();

  // A new run writing into out_dir (created; FailedPrecondition if it holds a
  // checkpoint already, which is never overwritten), or, with resume, the run
  // whose checkpoint is out_dir/checkpoint.pt, continued with its options,
  // counters and window of recent episodes, and the in-process replay buffer
  // from the snapshot written with that checkpoint (metrics rows after the
  // checkpoint's update are dropped, as they will come again). With
  // `remote`, batches come from it and no actor thread or local buffer is made.
  static absl::StatusOr<std::unique_ptr<Trainer>> Create(const TrainOptions& options, const std::string& out_dir,
                                                         bool resume,
                                                         std::unique_ptr<replay::BatchSource> remote = nullptr);

  // The options Create(requested, out_dir, resume, remote) runs with: the
  // checkpoint's when resuming (but this machine's thread counts, and
  // actor_threads 0 exactly when `remote`), else `requested`.
  static absl::StatusOr<TrainOptions> RunOptions(const TrainOptions& requested, const std::string& out_dir, bool resume,
                                                 bool remote);

  // Trains until the update budget is spent or Stop() is called, then writes
  // the final checkpoint and (unless stopped) the evaluation. on_eval sees
  // each periodic evaluation.
  absl::Status Run(const std::function<void(const TrainProgress&)>& on_progress,
                   const std::function<void(const PeriodicEval&)>& on_eval = nullptr);
  // Asks Run() to finish after the current update; closes board().
  void Stop();

  // Env steps taken by actors since their last report, and the episodes that
  // ended in them. The report that ends the warm-up republishes the policy
  // with random_actions cleared.
  void ReportEpisodes(int actor_id, int64_t env_steps, const std::vector<env::EpisodeRecord>& episodes);
  // An actor's answer to the evaluation request of update `id` (an
  // environment only actors step): the first answer of the asked count is
  // taken, a late or second one ignored (OK); InvalidArgument for another count.
  absl::Status ReportEvaluation(int actor_id, int64_t id, const std::vector<env::EpisodeRecord>& episodes);
  TrainStatus Status() const;
  // Every actor that reported, by id: its env steps and their recent rate.
  std::vector<ActorActivity> Actors() const;
  // The replay it samples from, as last seen (the rate limiter's state among it).
  replay::ReplayInfo ReplayInfo() const;
  // The policy for the actors: published every push_every updates (again,
  // with random_actions cleared, when the warm-up ends), and with done set
  // when the budget is spent.
  const PolicyBoard& board() const;
  const TrainOptions& options() const;

 private:
  struct Impl;
  explicit Trainer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::job
