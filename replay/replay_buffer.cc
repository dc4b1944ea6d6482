#include "replay/replay_buffer.h"

#include <algorithm>
#include <cstring>
#include <utility>
#include <vector>

#include "absl/synchronization/notification.h"
#include "common/deadline.h"
#include "fmt/format.h"
#include "replay/snapshot_format.h"

namespace desac::replay {
namespace {

// Writers remembered for resends; beyond it the one idle longest is forgotten.
constexpr size_t kMaxWriters = 4096;

absl::Status NotASnapshot(const std::string& why) {
  return absl::InvalidArgumentError("not a usable replay snapshot: " + why);
}

}  // namespace

absl::Status ReplayBufferOptions::Validate() const {
  if (auto s = spec.Validate(); !s.ok()) return s;
  if (capacity < 1) return absl::InvalidArgumentError(fmt::format("capacity must be >= 1, got {}", capacity));
  if (auto s = limiter.Validate(); !s.ok()) return s;
  if (limiter.min_size_to_sample > capacity) {
    return absl::InvalidArgumentError(
        fmt::format("min_size_to_sample ({}) exceeds the capacity ({})", limiter.min_size_to_sample, capacity));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ReplayBuffer>> ReplayBuffer::Create(const ReplayBufferOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  return std::unique_ptr<ReplayBuffer>(new ReplayBuffer(options));
}

ReplayBuffer::ReplayBuffer(const ReplayBufferOptions& options)
    : options_(options), storage_(options.spec), limiter_(options.limiter), random_(options.seed) {
  storage_.Resize(options.capacity);
}

absl::Status ReplayBuffer::CheckChunk(const Transitions& chunk, const ChunkId& id) const {
  if (id.writer != 0 && id.sequence < 1) {
    return absl::InvalidArgumentError(fmt::format("chunk sequence must be >= 1, got {}", id.sequence));
  }
  if (auto s = CheckShape(chunk); !s.ok()) return s;
  return ValidateTransitions(chunk, options_.bounds);
}

void ReplayBuffer::Enqueue(InsertRequest* request) {
  request->progress = {};
  EnqueueChecked({request, nullptr}, CheckChunk(*request->chunk, request->id));
}

void ReplayBuffer::Enqueue(SampleRequest* request) { EnqueueChecked({nullptr, request}, absl::OkStatus()); }

void ReplayBuffer::EnqueueChecked(Waiting w, const absl::Status& valid) {
  Completions done;
  {
    absl::MutexLock lock(&mu_);
    if (!valid.ok()) {
      ++rejected_chunks_;
      done.push_back({w.insert, nullptr, valid});
    } else {
      waiting_.push_back(w);
      Advance(&done);  // closed: it ends with Cancelled
    }
  }
  Run(done);
}

void ReplayBuffer::Advance(Completions* done) {
  for (bool again = true; again;) {
    again = false;
    for (auto it = waiting_.begin(); it != waiting_.end();) {
      absl::Status s;
      if (it->insert != nullptr) {
        InsertRequest& r = *it->insert;
        const int64_t before = r.progress.rows;
        s = InsertNow(*r.chunk, r.id, &r.progress.rows);
        if (r.progress.rows > before || s.ok()) {
          again |= r.progress.rows > before;
          r.progress.inserted = limiter_.inserted();
          r.progress.sampled = limiter_.sampled();
        }
      } else {
        s = SampleNow(it->sample->n, it->sample->out);
        again |= s.ok();
      }
      if (absl::IsUnavailable(s)) {
        ++it;
        continue;
      }
      done->push_back({it->insert, it->sample, s});
      it = waiting_.erase(it);
    }
  }
}

void ReplayBuffer::Run(Completions& done) {
  for (Completion& c : done) {
    if (c.insert != nullptr) {
      const InsertProgress progress = c.insert->progress;  // the request may be queued again in on_done
      c.insert->on_done(c.status, progress);
    } else {
      c.sample->on_done(c.status);
    }
  }
}

template <typename Request>
bool ReplayBuffer::WithdrawWaiting(Request* request, Request* Waiting::*field) {
  absl::MutexLock lock(&mu_);
  const auto it = std::find_if(waiting_.begin(), waiting_.end(), [&](const Waiting& w) { return w.*field == request; });
  if (it == waiting_.end()) return false;
  waiting_.erase(it);
  return true;
}

bool ReplayBuffer::Withdraw(InsertRequest* request) { return WithdrawWaiting(request, &Waiting::insert); }
bool ReplayBuffer::Withdraw(SampleRequest* request) { return WithdrawWaiting(request, &Waiting::sample); }

namespace {

// A blocking call's wait for its request's on_done, up to a deadline.
class Wait {
 public:
  void Done(const absl::Status& s) {
    status_ = s;
    done_.Notify();
  }
  // False at the deadline; then the caller withdraws the request, or, if it
  // was no longer waiting, calls Finish.
  bool Until(absl::Time until) { return done_.WaitForNotificationWithDeadline(until); }
  absl::Status Finish() {
    done_.WaitForNotification();
    return status_;
  }

 private:
  absl::Notification done_;
  absl::Status status_;
};

}  // namespace

absl::Status ReplayBuffer::Insert(const Transitions& chunk, Clock::time_point deadline, InsertProgress* progress,
                                  const ChunkId& id) {
  Wait wait;
  InsertRequest request{&chunk, id, [&wait](const absl::Status& s, const InsertProgress&) { wait.Done(s); }, {}};
  Enqueue(&request);
  const absl::Status status = wait.Until(common::AbslDeadline(deadline)) || !Withdraw(&request)
                                  ? wait.Finish()
                                  : absl::DeadlineExceededError(fmt::format(
                                        "replay insert: rate limiter still full at the deadline; {} of {} inserted",
                                        request.progress.rows, chunk.size()));
  if (progress != nullptr) *progress = request.progress;
  return status;
}

absl::Status ReplayBuffer::Sample(int64_t n, Transitions* out, Clock::time_point deadline) {
  Wait wait;
  SampleRequest request{n, out, [&wait](const absl::Status& s) { wait.Done(s); }};
  Enqueue(&request);
  if (wait.Until(common::AbslDeadline(deadline)) || !Withdraw(&request)) return wait.Finish();
  const ReplayInfo info = Info();
  return absl::DeadlineExceededError(
      fmt::format("replay sample: no batch of {} allowed by the deadline (size {}, min size {})", n, info.size,
                  info.min_size_to_sample));
}

absl::Status ReplayBuffer::TryInsert(const Transitions& chunk, int64_t* done, const ChunkId& id) {
  const absl::Status valid = id.writer != 0 || *done == 0 ? CheckChunk(chunk, id) : absl::OkStatus();
  absl::Status status;
  Completions completed;
  {
    absl::MutexLock lock(&mu_);
    if (!valid.ok()) {
      ++rejected_chunks_;
      return valid;
    }
    const int64_t before = *done;
    status = InsertNow(chunk, id, done);
    if (*done > before) Advance(&completed);  // a waiting sample may go now
  }
  Run(completed);
  return status;
}

absl::Status ReplayBuffer::InsertNow(const Transitions& chunk, const ChunkId& id, int64_t* done) {
  if (closed_) {
    return absl::CancelledError(fmt::format("replay buffer closed; {} of {} inserted", *done, chunk.size()));
  }
  WriterPosition* position = nullptr;  // set while this chunk is its writer's newest
  if (id.writer != 0) {
    position = &Writer(id.writer);
    if (id.sequence < position->sequence) {
      *done = chunk.size();
      return absl::OkStatus();
    }
    if (id.sequence > position->sequence) *position = {id.sequence, 0, position->touched};
    *done = std::min(position->rows, chunk.size());
  }
  while (*done < chunk.size() && limiter_.CanInsert(1)) InsertRow(chunk, (*done)++);
  if (position != nullptr) {
    position->rows = *done;
    position->touched = limiter_.inserted();
  }
  if (*done == chunk.size()) return absl::OkStatus();
  return absl::UnavailableError(
      fmt::format("replay insert: rate limiter full; {} of {} inserted", *done, chunk.size()));
}

ReplayBuffer::WriterPosition& ReplayBuffer::Writer(uint64_t writer) {
  auto it = writers_.find(writer);
  if (it != writers_.end()) return it->second;
  if (writers_.size() >= kMaxWriters) {
    writers_.erase(std::min_element(writers_.begin(), writers_.end(),
                                    [](const auto& a, const auto& b) { return a.second.touched < b.second.touched; }));
  }
  return writers_[writer];
}

void ReplayBuffer::InsertRow(const Transitions& chunk, int64_t i) {
  storage_.Set(next_, chunk, i);
  next_ = (next_ + 1) % options_.capacity;
  size_ = std::min(size_ + 1, options_.capacity);
  limiter_.Inserted(1);
}

absl::Status ReplayBuffer::CheckShape(const Transitions& chunk) const {
  if (chunk.observation_size == options_.spec.observation_size && chunk.action_size == options_.spec.action_size) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      fmt::format("chunk has observations of {} and actions of {} values; this replay stores '{}' ({} and {})",
                  chunk.observation_size, chunk.action_size, options_.spec.name, options_.spec.observation_size,
                  options_.spec.action_size));
}

absl::Status ReplayBuffer::TrySample(int64_t n, Transitions* out) {
  absl::Status status;
  Completions completed;
  {
    absl::MutexLock lock(&mu_);
    status = SampleNow(n, out);
    if (status.ok()) Advance(&completed);  // a waiting insert may go now
  }
  Run(completed);
  return status;
}

absl::Status ReplayBuffer::SampleNow(int64_t n, Transitions* out) {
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
    const int64_t row =
        static_cast<int64_t>((static_cast<uint64_t>(random_.NextU32()) * static_cast<uint64_t>(size_)) >> 32);
    out->Set(i, storage_, row);
  }
  limiter_.Sampled(n);
}

void ReplayBuffer::ReturnSamples(int64_t n) {
  Completions done;
  {
    absl::MutexLock lock(&mu_);
    limiter_.Unsampled(n);
    Advance(&done);
  }
  Run(done);
}

bool ReplayBuffer::AwaitWaitingInserts(int64_t n, Clock::time_point deadline) const {
  const auto held = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return closed_ ||
           std::count_if(waiting_.begin(), waiting_.end(), [](const Waiting& w) { return w.insert != nullptr; }) >= n;
  };
  absl::MutexLock lock(&mu_);
  return mu_.AwaitWithDeadline(absl::Condition(&held), common::AbslDeadline(deadline));
}

void ReplayBuffer::Close() {
  Completions done;
  {
    absl::MutexLock lock(&mu_);
    closed_ = true;
    Advance(&done);  // every waiting request ends with Cancelled
  }
  Run(done);
}

ReplayInfo ReplayBuffer::Info() const {
  absl::MutexLock lock(&mu_);
  return InfoLocked();
}

ReplayInfo ReplayBuffer::InfoLocked() const {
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
  for (const Waiting& w : waiting_) ++(w.insert != nullptr ? info.blocked_inserts : info.blocked_samples);
  info.closed = closed_;
  return info;
}

std::string ReplayBuffer::Snapshot(ReplayInfo* info) const {
  std::string bytes;
  {
    absl::MutexLock lock(&mu_);
    bytes = EncodeSnapshotLocked(info);
  }
  SealSnapshot(&bytes);
  return bytes;
}

std::string ReplayBuffer::EncodeSnapshotLocked(ReplayInfo* info) const {
  SnapshotHeader h;
  h.env_name = options_.spec.name;
  h.observation_size = options_.spec.observation_size;
  h.action_size = options_.spec.action_size;
  h.capacity = options_.capacity;
  h.size = size_;
  h.next = next_;
  h.inserted = limiter_.inserted();
  h.sampled = limiter_.sampled();
  h.rejected_chunks = rejected_chunks_;
  h.random = random_.state();
  for (const auto& [writer, p] : writers_) h.writers.push_back({writer, p.sequence, p.rows, p.touched});
  std::sort(h.writers.begin(), h.writers.end(),
            [](const SnapshotWriter& a, const SnapshotWriter& b) { return a.writer < b.writer; });
  if (info != nullptr) *info = InfoLocked();
  return EncodeSnapshot(h, storage_);
}

absl::Status ReplayBuffer::Restore(std::string_view bytes) {
  absl::StatusOr<DecodedSnapshot> decoded = DecodeSnapshot(bytes);
  if (!decoded.ok()) return decoded.status();
  const SnapshotHeader& h = decoded->header;
  const EnvSpec& spec = options_.spec;
  if (h.env_name != spec.name || h.observation_size != spec.observation_size || h.action_size != spec.action_size) {
    return absl::InvalidArgumentError(
        fmt::format("the replay snapshot holds '{}' ({} and {} values), this replay stores '{}' ({} and {})",
                    h.env_name, h.observation_size, h.action_size, spec.name, spec.observation_size, spec.action_size));
  }
  if (h.capacity != options_.capacity) {
    return absl::InvalidArgumentError(
        fmt::format("the replay snapshot has a capacity of {}, this replay {}: start it with the snapshot's",
                    h.capacity, options_.capacity));
  }
  if (h.writers.size() > kMaxWriters) {
    return NotASnapshot(fmt::format("{} writers, a replay remembers at most {}", h.writers.size(), kMaxWriters));
  }
  if (h.size > 0) {
    if (auto s = ValidateTransitions(decoded->rows, options_.bounds); !s.ok()) {
      return NotASnapshot(std::string(s.message()));
    }
  }
  std::unordered_map<uint64_t, WriterPosition> writers;
  for (const SnapshotWriter& p : h.writers) writers[p.writer] = {p.sequence, p.rows, p.touched};

  absl::MutexLock lock(&mu_);
  for (int64_t i = 0; i < h.size; ++i) storage_.Set(i, decoded->rows, i);
  size_ = h.size;
  next_ = h.next;
  limiter_.Restore(h.inserted, h.sampled);
  rejected_chunks_ = h.rejected_chunks;
  random_.set_state(h.random);
  writers_ = std::move(writers);
  return absl::OkStatus();
}

}  // namespace desac::replay
