// A training job: the learner loop with the curriculum, metrics, checkpoints
// and a final evaluation under its output directory. Embedded (`desac train`):
// actor threads and the in-process replay buffer in this process. Distributed
// (`desac learner`): batches come from a remote BatchSource, the policy goes
// out through board() and actors report episodes with ReportEpisodes().
//
// Thread-safe: Stop(), Status(), ReportEpisodes() and board() may be used from
// any thread while Run() runs.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "env/radar_env.h"
#include "env/rollout.h"
#include "learner/learner.h"
#include "learner/policy_board.h"
#include "replay/batch_source.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::learner {

struct TrainOptions {
  std::string preset = "fast";
  LearnerOptions learner;
  env::RadarEnvOptions env;  // its detection_scale is set by the curriculum
  // Detection scale by update count, "SCALE@FIRST_UPDATE,...".
  std::string curriculum = "1@0,4@200000,9@400000";
  int64_t updates = 1'000'000;
  int64_t replay_capacity = 150'000;
  // Env steps of uniformly random actions before the policy acts.
  int64_t warmup_steps = 5'000;
  // Rate limiter: transitions sampled per transition inserted (batch size x
  // updates per env step), the minimum size before the first update, and the
  // allowed drift (0 = 16 x max(batch, samples_per_insert)).
  double samples_per_insert = 256.0;
  int64_t min_replay_size = 5'000;
  double error_buffer = 0.0;
  int actor_threads = 1;  // 0: the actors are other processes
  int envs_per_actor = 16;
  // Weights go to the actors every push_every updates.
  int64_t push_every = 100;
  int64_t log_every = 1'000;
  int64_t checkpoint_every = 10'000;
  // Final evaluation at the last curriculum stage's detection scale, of the
  // last checkpoint and of best.pt.
  int64_t eval_episodes = 1'000;
  int eval_threads = 0;  // 0 = cores
  // Every eval_every updates (0 = never) the deterministic policy flies
  // eval_episodes_periodic episodes at the final detection scale; see
  // BetterEvaluation for how best.pt is chosen from them.
  int64_t eval_every = 5'000;
  int64_t eval_episodes_periodic = 100;

  absl::Status Validate() const;
  double ResolvedErrorBuffer() const;
};

// What a transition of this environment may hold: its OutputBounds with a
// 0.1% margin (float rounding), for the replay's inserts and the learner's batches.
replay::TransitionBounds TransitionBoundsFor(const env::RadarEnvOptions& env);

// "paper" (Table 2 and the paper's curriculum, ~1M updates) or "fast" (see
// docs/RESULTS.md for why). InvalidArgument for another name.
absl::StatusOr<TrainOptions> PresetOptions(std::string_view name);

void to_json(nlohmann::json& j, const TrainOptions& o);
// Overrides the fields present in `j` (a --config file or a checkpoint); unknown
// keys are an error.
absl::Status FromJson(const nlohmann::json& j, TrainOptions* o);

// One periodic evaluation (TrainOptions::eval_every).
struct PeriodicEval {
  int64_t update = 0;
  int curriculum_stage = 0;
  float detection_scale = 0;
  int64_t episodes = 0, detected = 0;
  double detection_rate = 0, detection_upper95 = 0;  // the Wilson interval's upper end
  double return_mean = 0, target_rate = 0, timeout_rate = 0;
  double seconds = 0;  // wall-clock it took
  bool best = false;   // it became best.pt
};

// The criterion of best.pt: only evaluations in the curriculum's last stage
// count (the policy has met the final radar); among them the lowest upper 95%
// Wilson bound of the detection probability wins, ties by the higher mean
// return, then the earlier update. Whether `candidate` beats `best`
// (`best` absent: the first evaluation of the last stage wins).
bool BetterEvaluation(const PeriodicEval& candidate, const PeriodicEval* best, int last_stage);

// What the job shows while it runs, once per log interval.
struct TrainProgress {
  int64_t updates = 0, total_updates = 0, env_steps = 0, episodes = 0;
  double seconds = 0, updates_per_second = 0, env_steps_per_second = 0, eta_seconds = 0;
  double recent_return = 0, recent_detection_rate = 0;  // over the last 100 episodes
  float detection_scale = 0;
  int curriculum_stage = 0;
  UpdateReport last;  // means over the interval
  double policy_lag = 0;  // mean over the interval; see TrainStatus
};

// ARCHITECTURE.md's status fields (GetStatus, `desac status --json`).
struct TrainStatus {
  std::string algo;
  int64_t train_steps = 0, total_train_steps = 0, env_steps = 0, weights_version = 0;
  double updates_per_second = 0, env_steps_per_second = 0;  // over the last ~10 s
  int actors_connected = 0;  // actor threads; the learner service counts remote ones
  int64_t replay_size = 0, replay_capacity = 0;
  float detection_scale = 0;
  int curriculum_stage = 0;
  double alpha = 0, critic_loss = 0, actor_loss = 0, epistemic_mean = 0, aleatoric_mean = 0;
  int64_t episodes = 0;
  double recent_return_mean = 0, recent_detection_rate = 0;  // over the last 100 episodes
  double uptime_seconds = 0;
  double data_wait_share = 0;  // of the learner loop's time over the last ~10 s, waiting for batches
  // Updates between the policy that chose a trained-on transition and the
  // learner, averaged over the last batch: how stale the data is.
  double policy_lag = 0;
  bool done = false;
};

// Every status field once, in ARCHITECTURE.md's order: f(name, field). The
// proto conversion, `desac status` (JSON) and tests all go through it; the
// proto's Status has exactly these fields under these names.
template <typename Status, typename F>
void ForEachStatusField(Status& s, F&& f) {
  f("algo", s.algo);
  f("train_steps", s.train_steps);
  f("total_train_steps", s.total_train_steps);
  f("env_steps", s.env_steps);
  f("weights_version", s.weights_version);
  f("updates_per_second", s.updates_per_second);
  f("env_steps_per_second", s.env_steps_per_second);
  f("actors_connected", s.actors_connected);
  f("replay_size", s.replay_size);
  f("replay_capacity", s.replay_capacity);
  f("detection_scale", s.detection_scale);
  f("curriculum_stage", s.curriculum_stage);
  f("alpha", s.alpha);
  f("critic_loss", s.critic_loss);
  f("actor_loss", s.actor_loss);
  f("epistemic_mean", s.epistemic_mean);
  f("aleatoric_mean", s.aleatoric_mean);
  f("episodes", s.episodes);
  f("recent_return_mean", s.recent_return_mean);
  f("recent_detection_rate", s.recent_detection_rate);
  f("uptime_seconds", s.uptime_seconds);
  f("data_wait_share", s.data_wait_share);
  f("policy_lag", s.policy_lag);
  f("done", s.done);
}

void to_json(nlohmann::json& j, const TrainStatus& s);

class Trainer {
 public:
  ~Trainer();

  // A new run writing into out_dir (created; FailedPrecondition if it holds a
  // checkpoint already, which is never overwritten), or, with resume, the run
  // whose checkpoint is out_dir/checkpoint.pt, continued with its options and
  // counters (the replay buffer is refilled, not restored; metrics rows after
  // the checkpoint's update are dropped, as they will come again). With
  // `remote`, batches come from it and no actor thread or local buffer is made.
  static absl::StatusOr<std::unique_ptr<Trainer>> Create(
      const TrainOptions& options, const std::string& out_dir, bool resume,
      std::unique_ptr<replay::BatchSource> remote = nullptr);

  // The options stored in the checkpoint of the run in out_dir.
  static absl::StatusOr<TrainOptions> ReadRunOptions(const std::string& out_dir);

  // Trains until the update budget is spent or Stop() is called, then writes
  // the final checkpoint and (unless stopped) the evaluation. on_eval sees
  // each periodic evaluation.
  absl::Status Run(const std::function<void(const TrainProgress&)>& on_progress,
                   const std::function<void(const PeriodicEval&)>& on_eval = nullptr);
  // Asks Run() to finish after the current update; closes board().
  void Stop();

  // Env steps taken by remote actors since their last report, and the episodes
  // that ended in them.
  void ReportEpisodes(int64_t env_steps, const std::vector<env::EpisodeRecord>& episodes);
  TrainStatus Status() const;
  // The policy for the actors: published every push_every updates, when the
  // warm-up ends, and with done set when the budget is spent.
  const PolicyBoard& board() const;
  const TrainOptions& options() const;

 private:
  struct Impl;
  explicit Trainer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::learner
