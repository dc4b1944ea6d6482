#include "job/in_process_actor.h"

#include <algorithm>

namespace desac::job {

absl::StatusOr<std::optional<actor::Policy>> BoardPolicySource::Newest(int64_t applied) {
  if (stop_.load()) return absl::CancelledError("the run is stopping");
  if (board_.serial() == applied) return std::nullopt;
  const int64_t samples = sink_.sampled_at_last_put() / batch_size_;
  const actor::Policy p = board_.LatestUpTo(first_version_ + std::max<int64_t>(samples - 1, 0));
  if (p.serial == applied) return std::nullopt;
  return p;
}

absl::Status ReplayBufferSink::Put(const replay::Transitions& chunk) {
  replay::InsertProgress progress;
  const absl::Status s = buffer_.Insert(chunk, replay::kNoDeadline, &progress);
  if (s.ok()) sampled_.store(progress.sampled);
  return s;
}

}  // namespace desac::job
