// What a training job shows: the progress line and metrics row of each log
// interval, and ARCHITECTURE.md's status (GetStatus, `desac status`). Each has
// one list of its fields; the JSON, the proto conversion and the readers all
// go through it.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "learner/learner.h"
#include "nlohmann/json_fwd.hpp"

namespace desac::job {

// Once per log interval.
struct TrainProgress {
  int64_t updates = 0, total_updates = 0, env_steps = 0, episodes = 0;
  double seconds = 0, updates_per_second = 0, env_steps_per_second = 0, eta_seconds = 0;
  double recent_return = 0, recent_detection_rate = 0;  // over the last 100 episodes
  float detection_scale = 0;
  int curriculum_stage = 0;
  learner::UpdateReport last;  // means over the interval
  double policy_lag = 0;       // mean over the interval; see TrainStatus
  double update_ms = 0;        // mean wall-clock of one update over the interval
};

// Every field of a metrics.jsonl training row once: f(name, field).
template <typename Progress, typename F>
void ForEachMetricsField(Progress& p, F&& f) {
  f("update", p.updates);
  f("env_steps", p.env_steps);
  f("episodes", p.episodes);
  f("seconds", p.seconds);
  f("updates_per_second", p.updates_per_second);
  f("env_steps_per_second", p.env_steps_per_second);
  f("critic_loss", p.last.critic_loss);
  f("actor_loss", p.last.actor_loss);
  f("alpha", p.last.alpha);
  f("epistemic_mean", p.last.epistemic_mean);
  f("aleatoric_mean", p.last.aleatoric_mean);
  f("q_mean", p.last.q_mean);
  f("log_pi_mean", p.last.log_pi_mean);
  f("update_ms", p.update_ms);
  f("policy_lag", p.policy_lag);
  f("recent_return_mean", p.recent_return);
  f("recent_detection_rate", p.recent_detection_rate);
  f("detection_scale", p.detection_scale);
  f("curriculum_stage", p.curriculum_stage);
}

// A metrics.jsonl training row, and back (fields the row lacks stay 0).
nlohmann::json MetricsRow(const TrainProgress& p);
TrainProgress ProgressFromMetricsRow(const nlohmann::json& row);

// One actor as the learner sees it: its reports' env steps, and their rate.
struct ActorActivity {
  int actor_id = 0;
  int64_t env_steps = 0;
  double env_steps_per_second = 0;  // over its reports of the last ~10 s
  double seconds_since_report = 0;
};

// Every ActorActivity field once: f(name, field).
template <typename Activity, typename F>
void ForEachActorActivityField(Activity& a, F&& f) {
  f("actor_id", a.actor_id);
  f("env_steps", a.env_steps);
  f("env_steps_per_second", a.env_steps_per_second);
  f("seconds_since_report", a.seconds_since_report);
}

// ARCHITECTURE.md's status fields.
struct TrainStatus {
  std::string algo;
  int64_t updates = 0, total_updates = 0, env_steps = 0, policy_version = 0;
  double updates_per_second = 0, env_steps_per_second = 0;  // over the last ~10 s
  int actors_connected = 0;                                 // actor threads; the learner service counts remote ones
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
  // Updates skipped for a non-finite value; batches refused (values the
  // environment cannot produce, versions newer than the learner's).
  int64_t skipped_updates = 0, refused_batches = 0;
  bool done = false;
};

// Every status field once, in ARCHITECTURE.md's order: f(name, field). The
// proto conversion, `desac status` (JSON and text) and tests all go through
// it; the proto's Status has exactly these fields under these names.
template <typename Status, typename F>
void ForEachStatusField(Status& s, F&& f) {
  f("algo", s.algo);
  f("updates", s.updates);
  f("total_updates", s.total_updates);
  f("env_steps", s.env_steps);
  f("policy_version", s.policy_version);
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
  f("skipped_updates", s.skipped_updates);
  f("refused_batches", s.refused_batches);
  f("done", s.done);
}

void to_json(nlohmann::json& j, const TrainStatus& s);

}  // namespace desac::job
