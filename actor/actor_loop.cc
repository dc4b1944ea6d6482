#include "actor/actor_loop.h"

#include <string>

#include "fmt/format.h"

namespace desac::actor {

absl::Status Run(ActorCore& core, PolicySource& policies, TransitionSink& sink, EpisodeReporter& reporter,
                 int64_t chunk_transitions) {
  Policy applied;
  int64_t evaluated = 0;  // the last evaluation request answered
  replay::Transitions pending(core.spec());
  std::vector<env::EpisodeRecord> ended;
  absl::Status status;
  while (true) {
    absl::StatusOr<std::optional<Policy>> newest = policies.Newest(applied.serial);
    if (!newest.ok()) {
      if (!absl::IsCancelled(newest.status())) status = newest.status();
      break;
    }
    if (newest->has_value()) {
      const Policy& p = **newest;
      if (auto s = core.SetPolicy(*p.weights, p.env_parameters); !s.ok()) {
        return absl::FailedPreconditionError(
            fmt::format("weights version {}: {}", p.weights->version, std::string(s.message())));
      }
      applied = p;
    }
    if (applied.evaluation && applied.evaluation->id != evaluated) {
      evaluated = applied.evaluation->id;
      std::vector<env::EpisodeRecord> episodes;
      if (auto s = core.Evaluate(*applied.evaluation, &episodes); !s.ok()) {
        status = s;
        break;
      }
      if (auto s = reporter.RecordEvaluation(evaluated, episodes); !s.ok()) {
        if (!absl::IsCancelled(s)) status = s;
        break;
      }
    }
    ended.clear();
    if (auto s = core.Step(policies.RandomActions(applied), &pending, &ended); !s.ok()) {
      status = s;
      break;
    }
    if (auto s = reporter.Record(core.envs(), ended); !s.ok()) {
      if (!absl::IsCancelled(s)) status = s;
      break;
    }
    if (pending.size() < chunk_transitions) continue;
    if (auto s = sink.Put(pending); !s.ok()) {
      if (!absl::IsCancelled(s)) status = s;
      break;
    }
    pending.Clear();
  }
  if (!status.ok()) return status;
  sink.Finish();
  reporter.Finish();
  return absl::OkStatus();
}

}  // namespace desac::actor
