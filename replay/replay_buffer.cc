#include "replay/replay_buffer.h"

#include <algorithm>

#include "fmt/format.h"

namespace desac::replay {

absl::Status ReplayBufferOptions::Validate() const {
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
    : options_(options), limiter_(options.limiter), random_(options.seed) {
  storage_.Resize(options.capacity);
}

absl::Status ReplayBuffer::Insert(const Transitions& chunk, Clock::time_point deadline,
                                  int64_t* inserted) {
  if (inserted != nullptr) *inserted = 0;
  absl::Status valid = ValidateTransitions(chunk, options_.bounds);
  std::unique_lock<std::mutex> lock(mu_);
  if (!valid.ok()) {
    ++rejected_chunks_;
    return valid;
  }
  // Inserters take turns, first come first served: a chunk goes in whole (or
  // up to its deadline) before the next one starts, so that no actor starves
  // while the rate limiter holds them back.
  const int64_t ticket = next_ticket_++;
  insert_queue_.push_back(ticket);
  struct LeaveQueue {
    ReplayBuffer* buffer;
    int64_t ticket;
    ~LeaveQueue() {
      auto& q = buffer->insert_queue_;
      q.erase(std::find(q.begin(), q.end(), ticket));
      buffer->can_insert_.notify_all();
    }
  } leave{this, ticket};
  for (int64_t i = 0; i < chunk.size(); ++i) {
    const auto may_insert = [&] { return insert_queue_.front() == ticket && limiter_.CanInsert(1); };
    if (!closed_ && !may_insert()) {
      ++blocked_inserts_;
      const bool ready = can_insert_.wait_until(lock, deadline, [&] { return closed_ || may_insert(); });
      --blocked_inserts_;
      if (!ready) {
        return absl::DeadlineExceededError(fmt::format(
            "replay insert: rate limiter still full at the deadline; {} of {} inserted", i,
            chunk.size()));
      }
    }
    if (closed_) {
      return absl::CancelledError(
          fmt::format("replay buffer closed; {} of {} inserted", i, chunk.size()));
    }
    const int64_t row = next_;
    std::copy_n(&chunk.observations[i * kObservationSize], kObservationSize,
                &storage_.observations[row * kObservationSize]);
    std::copy_n(&chunk.next_observations[i * kObservationSize], kObservationSize,
                &storage_.next_observations[row * kObservationSize]);
    storage_.actions[row] = chunk.actions[i];
    storage_.rewards[row] = chunk.rewards[i];
    storage_.terminated[row] = chunk.terminated[i];
    storage_.versions[row] = chunk.versions[i];
    next_ = (next_ + 1) % options_.capacity;
    size_ = std::min(size_ + 1, options_.capacity);
    limiter_.Inserted(1);
    if (inserted != nullptr) *inserted = i + 1;
  }
  can_sample_.notify_all();  // under the lock: `leave` still needs it
  return absl::OkStatus();
}

absl::Status ReplayBuffer::Sample(int64_t n, Transitions* out, Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mu_);
  if (!closed_ && !limiter_.CanSample(n)) {
    ++blocked_samples_;
    const bool ready =
        can_sample_.wait_until(lock, deadline, [&] { return closed_ || limiter_.CanSample(n); });
    --blocked_samples_;
    if (!ready) {
      return absl::DeadlineExceededError(fmt::format(
          "replay sample: no batch of {} allowed by the deadline (size {}, min size {})", n, size_,
          options_.limiter.min_size_to_sample));
    }
  }
  if (closed_) return absl::CancelledError("replay buffer closed");
  out->Resize(n);
  for (int64_t i = 0; i < n; ++i) {
    // Lemire's multiply-shift maps 32 random bits to [0, size_).
    const int64_t row = static_cast<int64_t>(
        (static_cast<uint64_t>(random_.NextU32()) * static_cast<uint64_t>(size_)) >> 32);
    std::copy_n(&storage_.observations[row * kObservationSize], kObservationSize,
                &out->observations[i * kObservationSize]);
    std::copy_n(&storage_.next_observations[row * kObservationSize], kObservationSize,
                &out->next_observations[i * kObservationSize]);
    out->actions[i] = storage_.actions[row];
    out->rewards[i] = storage_.rewards[row];
    out->terminated[i] = storage_.terminated[row];
    out->versions[i] = storage_.versions[row];
  }
  limiter_.Sampled(n);
  lock.unlock();
  can_insert_.notify_all();
  return absl::OkStatus();
}

void ReplayBuffer::Close() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    closed_ = true;
  }
  can_insert_.notify_all();
  can_sample_.notify_all();
}

ReplayInfo ReplayBuffer::Info() const {
  std::lock_guard<std::mutex> lock(mu_);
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
