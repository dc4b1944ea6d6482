#include "replay/replay_buffer.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <utility>
#include <vector>

#include "absl/synchronization/notification.h"
#include "common/deadline.h"
#include "fmt/format.h"

namespace desac::replay {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "snapshots are little-endian byte images");

// Writers remembered for resends; beyond it the one idle longest is forgotten.
constexpr size_t kMaxWriters = 4096;
constexpr char kSnapshotMagic[8] = {'D', 'E', 'S', 'A', 'C', 'R', 'P', 'L'};
constexpr uint32_t kSnapshotFormat = 1;
// Magic, format, checksum of the payload, payload length.
constexpr size_t kSnapshotHeaderBytes = sizeof kSnapshotMagic + 4 + 4 + 8;

class ByteWriter {
 public:
  template <typename T>
  void Put(const T& value) {
    Append(&value, 1);
  }
  template <typename T>
  void Append(const T* values, size_t n) {
    out_.append(reinterpret_cast<const char*>(values), n * sizeof(T));
  }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
};

// Reads what ByteWriter wrote; every read fails once the bytes run out.
class ByteReader {
 public:
  explicit ByteReader(std::string_view in) : in_(in) {}
  template <typename T>
  bool Get(T* value) {
    return Take(value, 1);
  }
  template <typename T>
  bool Take(T* values, size_t n) {
    if (n > in_.size() / sizeof(T)) return false;
    std::memcpy(values, in_.data(), n * sizeof(T));
    in_.remove_prefix(n * sizeof(T));
    return true;
  }
  size_t left() const { return in_.size(); }

 private:
  std::string_view in_;
};

uint32_t Checksum(std::string_view bytes) {
  uLong crc = crc32(0L, Z_NULL, 0);
  while (!bytes.empty()) {  // crc32 takes uInt lengths
    const uInt n = static_cast<uInt>(std::min<size_t>(bytes.size(), 1u << 30));
    crc = crc32(crc, reinterpret_cast<const Bytef*>(bytes.data()), n);
    bytes.remove_prefix(n);
  }
  return static_cast<uint32_t>(crc);
}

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
  ByteWriter w;
  w.bytes().resize(kSnapshotHeaderBytes);
  {
    absl::MutexLock lock(&mu_);
    const EnvSpec& spec = options_.spec;
    w.Put(static_cast<uint32_t>(spec.name.size()));
    w.Append(spec.name.data(), spec.name.size());
    w.Put(static_cast<int32_t>(spec.observation_size));
    w.Put(static_cast<int32_t>(spec.action_size));
    w.Put(options_.capacity);
    w.Put(size_);
    w.Put(next_);
    w.Put(limiter_.inserted());
    w.Put(limiter_.sampled());
    w.Put(rejected_chunks_);
    w.Put(random_.state());
    std::vector<std::pair<uint64_t, WriterPosition>> writers(writers_.begin(), writers_.end());
    std::sort(writers.begin(), writers.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    w.Put(static_cast<uint64_t>(writers.size()));
    for (const auto& [writer, p] : writers) {
      w.Put(writer);
      w.Put(p.sequence);
      w.Put(p.rows);
      w.Put(p.touched);
    }
    // Rows [0, size) are the filled ones, full or not.
    w.Append(storage_.observations.data(), size_ * spec.observation_size);
    w.Append(storage_.actions.data(), size_ * spec.action_size);
    w.Append(storage_.rewards.data(), size_);
    w.Append(storage_.next_observations.data(), size_ * spec.observation_size);
    w.Append(storage_.terminated.data(), size_);
    w.Append(storage_.versions.data(), size_);
    if (info != nullptr) *info = InfoLocked();
  }
  std::string& bytes = w.bytes();
  const std::string_view payload = std::string_view(bytes).substr(kSnapshotHeaderBytes);
  const uint32_t checksum = Checksum(payload);
  const uint64_t length = payload.size();
  char* header = bytes.data();
  std::memcpy(header, kSnapshotMagic, sizeof kSnapshotMagic);
  std::memcpy(header + 8, &kSnapshotFormat, 4);
  std::memcpy(header + 12, &checksum, 4);
  std::memcpy(header + 16, &length, 8);
  return std::move(bytes);
}

absl::Status ReplayBuffer::Restore(std::string_view bytes) {
  if (bytes.size() < kSnapshotHeaderBytes || std::memcmp(bytes.data(), kSnapshotMagic, 8) != 0) {
    return NotASnapshot("no snapshot header");
  }
  uint32_t format, checksum;
  uint64_t length;
  std::memcpy(&format, bytes.data() + 8, 4);
  std::memcpy(&checksum, bytes.data() + 12, 4);
  std::memcpy(&length, bytes.data() + 16, 8);
  if (format != kSnapshotFormat) {
    return NotASnapshot(fmt::format("format {}, this build reads {}", format, kSnapshotFormat));
  }
  const std::string_view payload = bytes.substr(kSnapshotHeaderBytes);
  if (payload.size() != length) {
    return NotASnapshot(
        fmt::format("{} bytes after the header, the header says {} (cut short?)", payload.size(), length));
  }
  if (Checksum(payload) != checksum) return NotASnapshot("checksum mismatch (corrupt)");

  ByteReader r(payload);
  uint32_t name_size = 0;
  int32_t observation_size = 0, action_size = 0;
  int64_t capacity = 0, size = 0, next = 0, inserted = 0, sampled = 0, rejected = 0;
  common::Xoshiro128State random{};
  uint64_t writer_count = 0;
  std::string name;
  if (!r.Get(&name_size) || name_size > r.left()) return NotASnapshot("cut short");
  name.resize(name_size);
  if (!r.Take(name.data(), name_size) || !r.Get(&observation_size) || !r.Get(&action_size) || !r.Get(&capacity) ||
      !r.Get(&size) || !r.Get(&next) || !r.Get(&inserted) || !r.Get(&sampled) || !r.Get(&rejected) || !r.Get(&random) ||
      !r.Get(&writer_count)) {
    return NotASnapshot("cut short");
  }
  const EnvSpec& spec = options_.spec;
  if (name != spec.name || observation_size != spec.observation_size || action_size != spec.action_size) {
    return absl::InvalidArgumentError(
        fmt::format("the replay snapshot holds '{}' ({} and {} values), this replay stores '{}' ({} and {})", name,
                    observation_size, action_size, spec.name, spec.observation_size, spec.action_size));
  }
  if (capacity != options_.capacity) {
    return absl::InvalidArgumentError(
        fmt::format("the replay snapshot has a capacity of {}, this replay {}: start it with the snapshot's", capacity,
                    options_.capacity));
  }
  if (size < 0 || size > capacity || next < 0 || next >= capacity || (size < capacity && next != size) ||
      inserted < size || sampled < 0 || rejected < 0 || writer_count > kMaxWriters) {
    return NotASnapshot(fmt::format("inconsistent counts (size {}, next {}, inserted {}, sampled {}, writers {})", size,
                                    next, inserted, sampled, writer_count));
  }
  std::unordered_map<uint64_t, WriterPosition> writers;
  for (uint64_t k = 0; k < writer_count; ++k) {
    uint64_t writer;
    WriterPosition p;
    if (!r.Get(&writer) || !r.Get(&p.sequence) || !r.Get(&p.rows) || !r.Get(&p.touched)) {
      return NotASnapshot("cut short");
    }
    writers[writer] = p;
  }
  Transitions rows(spec);
  rows.Resize(size);
  if (!r.Take(rows.observations.data(), rows.observations.size()) ||
      !r.Take(rows.actions.data(), rows.actions.size()) || !r.Take(rows.rewards.data(), rows.rewards.size()) ||
      !r.Take(rows.next_observations.data(), rows.next_observations.size()) ||
      !r.Take(rows.terminated.data(), rows.terminated.size()) || !r.Take(rows.versions.data(), rows.versions.size())) {
    return NotASnapshot("cut short");
  }
  if (r.left() != 0) return NotASnapshot(fmt::format("{} bytes left over", r.left()));
  if (size > 0) {
    if (auto s = ValidateTransitions(rows, options_.bounds); !s.ok()) {
      return NotASnapshot(std::string(s.message()));
    }
  }

  absl::MutexLock lock(&mu_);
  for (int64_t i = 0; i < size; ++i) storage_.Set(i, rows, i);
  size_ = size;
  next_ = next;
  limiter_.Restore(inserted, sampled);
  rejected_chunks_ = rejected;
  random_.set_state(random);
  writers_ = std::move(writers);
  return absl::OkStatus();
}

}  // namespace desac::replay
