#include "replay/replay_buffer.h"

#include <algorithm>

#include "common/deadline.h"
#include "fmt/format.h"

namespace desac::replay {

absl::Status ReplayBufferOptions::Validate() const {
  if (auto s = spec.Validate(); !s.ok()) return s;
  if (capacity < 1) return absl::InvalidArgumentError(fmt::format("capacity must be >= 1, got {}", capacity));
  if (auto s = limiter.Validate(); !s.ok()) return s;
  if (limiter.min_size_to_sample > capacity) {
    return absl::InvalidArgumentError(
        fmt::format("min_size_to_sample ({}) exceeds the capacity ({})", limiter.min_size_to_sample,
                    capacity));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ReplayBuffer>> ReplayBuffer::Create(
    const ReplayBufferOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  return std::unique_ptr<ReplayBuffer>(new ReplayBuffer(options));
}

ReplayBuffer::ReplayBuffer(const ReplayBufferOptions& options)
    : options_(options), storage_(options.spec), limiter_(options.limiter), random_(options.seed) {
  storage_.Resize(options.capacity);
}

absl::Status ReplayBuffer::Insert(const Transitions& chunk, Clock::time_point deadline, int64_t* inserted,
                                  int64_t* sampled_before) {
  if (inserted != nullptr) *inserted = 0;
  absl::Status valid = CheckChunk(chunk);
  const absl::Time until = common::AbslDeadline(deadline);
  absl::MutexLock lock(&mu_);
  if (!valid.ok()) {
    ++rejected_chunks_;
    return valid;
  }
  // Inserters take turns, first come first served: a chunk goes in whole (or
  // up to its deadline) before the next one starts, so that no actor starves
  // while the rate limiter holds them back.
  const int64_t ticket = next_ticket_++;
  insert_queue_.push_back(ticket);
  const absl::Status status = InsertInTurn(chunk, ticket, until, inserted, sampled_before);
  insert_queue_.erase(std::find(insert_queue_.begin(), insert_queue_.end(), ticket));
  return status;
}

absl::Status ReplayBuffer::InsertInTurn(const Transitions& chunk, int64_t ticket, absl::Time until,
                                        int64_t* inserted, int64_t* sampled_before) {
  const auto may_insert = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return closed_ || (insert_queue_.front() == ticket && limiter_.CanInsert(1));
  };
  for (int64_t i = 0; i < chunk.size(); ++i) {
    if (!may_insert()) {
      ++blocked_inserts_;
      const bool ready = mu_.AwaitWithDeadline(absl::Condition(&may_insert), until);
      --blocked_inserts_;
      if (!ready) {
        return absl::DeadlineExceededError(fmt::format(
            "replay insert: rate limiter still full at the deadline; {} of {} inserted", i, chunk.size()));
      }
    }
    if (closed_) return absl::CancelledError(fmt::format("replay buffer closed; {} of {} inserted", i, chunk.size()));
    InsertRow(chunk, i);
    if (inserted != nullptr) *inserted = i + 1;
  }
  if (sampled_before != nullptr) *sampled_before = limiter_.sampled();
  return absl::OkStatus();
}

absl::Status ReplayBuffer::TryInsert(const Transitions& chunk, int64_t* done) {
  absl::Status valid = *done == 0 ? CheckChunk(chunk) : absl::OkStatus();
  absl::MutexLock lock(&mu_);
  if (!valid.ok()) {
    ++rejected_chunks_;
    return valid;
  }
  if (closed_) {
    return absl::CancelledError(fmt::format("replay buffer closed; {} of {} inserted", *done, chunk.size()));
  }
  // Blocked Insert calls came first.
  while (*done < chunk.size() && insert_queue_.empty() && limiter_.CanInsert(1)) InsertRow(chunk, (*done)++);
  if (*done == chunk.size()) return absl::OkStatus();
  return absl::UnavailableError(
      fmt::format("replay insert: rate limiter full; {} of {} inserted", *done, chunk.size()));
}

void ReplayBuffer::InsertRow(const Transitions& chunk, int64_t i) {
  storage_.Set(next_, chunk, i);
  next_ = (next_ + 1) % options_.capacity;
  size_ = std::min(size_ + 1, options_.capacity);
  limiter_.Inserted(1);
}

absl::Status ReplayBuffer::CheckChunk(const Transitions& chunk) const {
  if (auto s = CheckShape(chunk); !s.ok()) return s;
  return ValidateTransitions(chunk, options_.bounds);
}

absl::Status ReplayBuffer::CheckShape(const Transitions& chunk) const {
  if (chunk.observation_size == options_.spec.observation_size && chunk.action_size == options_.spec.action_size) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(fmt::format(
      "chunk has observations of {} and actions of {} values; this replay stores '{}' ({} and {})",
      chunk.observation_size, chunk.action_size, options_.spec.name, options_.spec.observation_size,
      options_.spec.action_size));
}

absl::Status ReplayBuffer::Sample(int64_t n, Transitions* out, Clock::time_point deadline) {
  const absl::Time until = common::AbslDeadline(deadline);
  absl::MutexLock lock(&mu_);
  const auto may_sample = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || MaySample(n); };
  if (!may_sample()) {
    ++blocked_samples_;
    const bool ready = mu_.AwaitWithDeadline(absl::Condition(&may_sample), until);
    --blocked_samples_;
    if (!ready) {
      return absl::DeadlineExceededError(fmt::format(
          "replay sample: no batch of {} allowed by the deadline (size {}, min size {})", n, size_,
          options_.limiter.min_size_to_sample));
    }
  }
  if (closed_) return absl::CancelledError("replay buffer closed");
  Draw(n, out);
  return absl::OkStatus();
}

absl::Status ReplayBuffer::TrySample(int64_t n, Transitions* out) {
  absl::MutexLock lock(&mu_);
  if (closed_) return absl::CancelledError("replay buffer closed");
  if (!MaySample(n)) {
    return absl::UnavailableError(fmt::format("replay sample: no batch of {} allowed now (size {}, min size {})", n,
                                              size_, options_.limiter.min_size_to_sample));
  }
  Draw(n, out);
  return absl::OkStatus();
}

bool ReplayBuffer::MaySample(int64_t n) const {
  const bool saturate = options_.sample_when_saturated && options_.limiter.samples_per_insert > 0;
  return limiter_.CanSample(n) && !(saturate && limiter_.CanInsert(1));
}

void ReplayBuffer::Draw(int64_t n, Transitions* out) {
  out->observation_size = storage_.observation_size;
  out->action_size = storage_.action_size;
  out->Resize(n);
  for (int64_t i = 0; i < n; ++i) {
    // Lemire's multiply-shift maps 32 random bits to [0, size_).
    const int64_t row = static_cast<int64_t>(
        (static_cast<uint64_t>(random_.NextU32()) * static_cast<uint64_t>(size_)) >> 32);
    out->Set(i, storage_, row);
  }
  limiter_.Sampled(n);
}

void ReplayBuffer::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
}

ReplayInfo ReplayBuffer::Info() const {
  absl::MutexLock lock(&mu_);
  ReplayInfo info;
  info.size = size_;
  info.capacity = options_.capacity;
  info.inserted = limiter_.inserted();
  info.sampled = limiter_.sampled();
  info.rejected_chunks = rejected_chunks_;
  info.samples_per_insert = options_.limiter.samples_per_insert;
  info.min_size_to_sample = options_.limiter.min_size_to_sample;
  info.limiter_diff = limiter_.diff();
  info.limiter_min_diff = limiter_.min_diff();
  info.limiter_max_diff = limiter_.max_diff();
  info.blocked_inserts = blocked_inserts_;
  info.blocked_samples = blocked_samples_;
  info.closed = closed_;
  return info;
}

}  // namespace desac::replay
