#include "job/in_process_actor.h"

namespace desac::job {

absl::StatusOr<std::optional<actor::Policy>> BoardPolicySource::Newest(int64_t applied) {
  if (stop_.load()) return absl::CancelledError("the run is stopping");
  if (board_.serial() == applied) return std::nullopt;
  return board_.Latest();
}

absl::Status ReplayBufferSink::Put(const replay::Transitions& chunk) {
  int64_t inserted = 0;
  return buffer_.Insert(chunk, replay::kNoDeadline, &inserted);
}

}  // namespace desac::job
