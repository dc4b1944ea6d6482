// The one actor loop of both deployments: apply the newest policy, step the
// environments, hand the transitions to a sink, report the steps and the
// episodes. Where the policy comes from and where the data goes is behind
// three interfaces, as the learner's batches are behind replay::BatchSource:
//
//   in process (`desac train`)   the job's PolicyBoard, the replay buffer, the trainer's counters
//   remote (`desac actor`)       the learner's SubscribeWeights stream, the replay's Insert
//                                stream, ReportEpisodes calls (rpc/remote_actor.h)
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "actor/actor_core.h"
#include "env/rollout.h"
#include "model/weights.h"
#include "replay/transitions.h"

namespace desac::actor {

// One publication of the learner's policy.
struct Policy {
  std::shared_ptr<const model::WeightsSnapshot> weights;  // version = learner updates
  int curriculum_stage = 0;
  EnvParameters env_parameters;  // the curriculum stage's
  bool random_actions = false;   // still in the warm-up
  bool done = false;             // the learner has spent its budget
  // Set while the learner waits for this policy's evaluation.
  std::optional<EvaluationRequest> evaluation;
  int64_t serial = 0;  // 1, 2, ... per publication; 0 = nothing yet
};

// Implementations say whether they are thread-safe; the loop calls them from
// its one thread.
class PolicySource {
 public:
  virtual ~PolicySource() = default;
  // The newest policy if its serial is not `applied`, else nullopt; never
  // blocks. Cancelled once the actor is to stop; another error ends its run.
  virtual absl::StatusOr<std::optional<Policy>> Newest(int64_t applied) = 0;
  // Whether the next step takes uniform random actions (the warm-up), given
  // the policy applied last: its flag, unless the source knows better.
  virtual bool RandomActions(const Policy& applied) { return applied.random_actions; }
};

class TransitionSink {
 public:
  virtual ~TransitionSink() = default;
  // Takes the whole chunk, blocking while the replay refuses (the rate
  // limiter). Cancelled once the actor is to stop; another error ends its run.
  virtual absl::Status Put(const replay::Transitions& chunk) = 0;
  // After the last Put of a run that ended well or was stopped.
  virtual void Finish() {}
};

class EpisodeReporter {
 public:
  virtual ~EpisodeReporter() = default;
  // After every step: the env steps it took and the episodes that ended.
  // Cancelled once the actor is to stop; another error ends its run.
  virtual absl::Status Record(int64_t env_steps, const std::vector<env::EpisodeRecord>& ended) = 0;
  // The episodes of evaluation request `id`, in episode order; errors as Record's.
  virtual absl::Status RecordEvaluation(int64_t id, const std::vector<env::EpisodeRecord>& episodes) = 0;
  virtual void Finish() {}
};

// Acts until the source, the sink or the reporter says Cancelled (OK) or
// fails (that error; FailedPrecondition for weights that do not fit the core). Hands the
// sink a chunk once it holds at least `chunk_transitions` (a step's K at least).
// A policy with an evaluation request not yet answered is evaluated first
// (ActorCore::Evaluate; its error ends the run) and the episodes go to the
// reporter's RecordEvaluation.
absl::Status Run(ActorCore& core, PolicySource& policies, TransitionSink& sink, EpisodeReporter& reporter,
                 int64_t chunk_transitions);

}  // namespace desac::actor
