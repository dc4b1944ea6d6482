#include "replay/checkpoint.h"

#include <chrono>
#include <cmath>
#include <filesystem>

#include "common/durable_file.h"
#include "fmt/format.h"
#include "spdlog/spdlog.h"

namespace desac::replay {

absl::Status ReplayCheckpointOptions::Validate() const {
  if (!(std::isfinite(every_seconds) && every_seconds > 0)) {
    return absl::InvalidArgumentError(fmt::format("checkpoint period must be > 0 seconds, got {}", every_seconds));
  }
  return absl::OkStatus();
}

std::string ReplayCheckpointPath(const std::string& dir) {
  return (std::filesystem::path(dir) / "replay.snapshot").string();
}

absl::StatusOr<bool> RestoreFromFile(ReplayBuffer* buffer, const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return false;
  absl::StatusOr<std::string> bytes = common::ReadWholeFile(path);
  if (!bytes.ok()) {
    return absl::UnavailableError(fmt::format("replay snapshot: {}", std::string(bytes.status().message())));
  }
  if (auto s = buffer->Restore(*bytes); !s.ok()) {
    return absl::InvalidArgumentError(fmt::format("replay snapshot '{}': {}", path, std::string(s.message())));
  }
  return true;
}

ReplayCheckpointer::ReplayCheckpointer(ReplayBuffer* buffer, const ReplayCheckpointOptions& options)
    : buffer_(buffer), options_(options), path_(ReplayCheckpointPath(options.dir)) {}

absl::StatusOr<std::unique_ptr<ReplayCheckpointer>> ReplayCheckpointer::Start(ReplayBuffer* buffer,
                                                                              const ReplayCheckpointOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  std::error_code ec;
  std::filesystem::create_directories(options.dir, ec);
  if (ec) {
    return absl::UnavailableError(
        fmt::format("cannot create the replay checkpoint folder '{}': {}", options.dir, ec.message()));
  }
  common::RemoveStaleTemporaries(options.dir);
  std::unique_ptr<ReplayCheckpointer> c(new ReplayCheckpointer(buffer, options));
  absl::StatusOr<bool> restored = RestoreFromFile(buffer, c->path_);
  if (!restored.ok()) return restored.status();
  if (*restored) {
    const ReplayInfo info = buffer->Info();
    spdlog::info("replay: restored {} transitions ({} inserted, {} sampled since the run began) from {}", info.size,
                 info.inserted, info.sampled, c->path_);
    absl::MutexLock lock(&c->mu_);
    c->state_.size = info.size;
    c->state_.inserted = info.inserted;
    c->taken_at_ = Clock::now();
  }
  {
    absl::MutexLock lock(&c->mu_);
    c->stopped_ = false;  // from here on, Stop writes the final checkpoint
  }
  c->thread_ = std::thread([raw = c.get()] { raw->Loop(); });
  return c;
}

ReplayCheckpointer::~ReplayCheckpointer() { Stop(); }

namespace {

// "1.1 MB", "20.4 kB".
std::string SizeText(double bytes) {
  return bytes >= 1e6 ? fmt::format("{:.1f} MB", bytes / 1e6) : fmt::format("{:.1f} kB", bytes / 1e3);
}

}  // namespace

// Why a checkpoint may not fit: each is written beside the one it replaces.
std::string ReplayCheckpointer::SpaceNeeded(const ReplayInfo& taken, size_t snapshot_bytes) const {
  std::error_code no_previous, no_space_info;
  const uintmax_t old_bytes = std::filesystem::file_size(path_, no_previous);
  const std::filesystem::space_info space = std::filesystem::space(options_.dir, no_space_info);
  // A snapshot grows with the rows it holds: a full buffer's, from this one's bytes per row.
  const std::string full =
      taken.size > 0 && taken.capacity > taken.size
          ? fmt::format(" (a full buffer's, {} transitions: about {})", taken.capacity,
                        SizeText(static_cast<double>(snapshot_bytes) * taken.capacity / taken.size))
          : "";
  int64_t unacknowledged;
  {
    absl::MutexLock lock(&mu_);
    unacknowledged = taken.inserted - state_.inserted;
  }
  return fmt::format(
      "a checkpoint is written beside the one it replaces, so {} needs room for this one, {}{}, beside the "
      "previous one, {}: {} free; the {} transitions inserted since the previous one are not acknowledged until "
      "one is written (their actors keep them)",
      options_.dir, SizeText(static_cast<double>(snapshot_bytes)), full,
      no_previous ? std::string("none") : SizeText(static_cast<double>(old_bytes)),
      no_space_info ? std::string("unknown") : SizeText(static_cast<double>(space.available)), unacknowledged);
}

void ReplayCheckpointer::Loop() {
  const auto period = absl::Seconds(options_.every_seconds);
  while (true) {
    {
      absl::MutexLock lock(&mu_);
      if (mu_.AwaitWithTimeout(absl::Condition(&stopping_), period)) return;
    }
    if (auto s = WriteNow(); !s.ok())
      spdlog::warn("replay: checkpoint not written: {}; the next try in {} s", std::string(s.message()),
                   options_.every_seconds);
  }
}

void ReplayCheckpointer::Stop() {
  {
    absl::MutexLock lock(&mu_);
    if (stopped_) return;
    stopped_ = stopping_ = true;
  }
  if (thread_.joinable()) thread_.join();
  if (auto s = WriteNow(); !s.ok()) {
    spdlog::error("replay: final checkpoint not written: {}", std::string(s.message()));
    return;
  }
  const ReplayCheckpointState s = state();
  spdlog::info("replay: final checkpoint of {} transitions written to {}", s.size, path_);
}

absl::Status ReplayCheckpointer::WriteNow() {
  absl::MutexLock write_lock(&write_mu_);
  ReplayInfo taken;
  const Clock::time_point taken_at = Clock::now();
  const std::string bytes = buffer_->Snapshot(&taken);
  if (absl::Status s = common::WriteFileDurably(path_, bytes); !s.ok()) {
    return absl::Status(s.code(), fmt::format("{}; {}", std::string(s.message()), SpaceNeeded(taken, bytes.size())));
  }
  std::function<void(int64_t)> on_written;
  {
    absl::MutexLock lock(&mu_);
    ++state_.written;
    state_.inserted = taken.inserted;
    state_.size = taken.size;
    taken_at_ = taken_at;
    on_written = on_written_;
  }
  if (on_written) on_written(taken.inserted);
  return absl::OkStatus();
}

void ReplayCheckpointer::SetOnWritten(std::function<void(int64_t inserted)> on_written) {
  absl::MutexLock lock(&mu_);
  on_written_ = std::move(on_written);
}

ReplayCheckpointState ReplayCheckpointer::state() const {
  absl::MutexLock lock(&mu_);
  ReplayCheckpointState s = state_;
  if (taken_at_) s.age_seconds = std::chrono::duration<double>(Clock::now() - *taken_at_).count();
  return s;
}

}  // namespace desac::replay
