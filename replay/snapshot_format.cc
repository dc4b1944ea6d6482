#include "replay/snapshot_format.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>

#include "fmt/format.h"

namespace desac::replay {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "snapshots are little-endian byte images");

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

std::string EncodeSnapshot(const SnapshotHeader& h, const Transitions& storage) {
  ByteWriter w;
  w.bytes().resize(kSnapshotHeaderBytes);
  w.Put(static_cast<uint32_t>(h.env_name.size()));
  w.Append(h.env_name.data(), h.env_name.size());
  w.Put(h.observation_size);
  w.Put(h.action_size);
  w.Put(h.capacity);
  w.Put(h.size);
  w.Put(h.next);
  w.Put(h.inserted);
  w.Put(h.sampled);
  w.Put(h.rejected_chunks);
  w.Put(h.random);
  w.Put(static_cast<uint64_t>(h.writers.size()));
  for (const SnapshotWriter& p : h.writers) {
    w.Put(p.writer);
    w.Put(p.sequence);
    w.Put(p.rows);
    w.Put(p.touched);
  }
  // Rows [0, size) are the filled ones, full or not.
  const size_t n = static_cast<size_t>(h.size);
  w.Append(storage.observations.data(), n * h.observation_size);
  w.Append(storage.actions.data(), n * h.action_size);
  w.Append(storage.rewards.data(), n);
  w.Append(storage.next_observations.data(), n * h.observation_size);
  w.Append(storage.terminated.data(), n);
  w.Append(storage.versions.data(), n);
  return std::move(w.bytes());
}

void SealSnapshot(std::string* bytes) {
  const std::string_view payload = std::string_view(*bytes).substr(kSnapshotHeaderBytes);
  const uint32_t checksum = Checksum(payload);
  const uint64_t length = payload.size();
  char* header = bytes->data();
  std::memcpy(header, kSnapshotMagic, sizeof kSnapshotMagic);
  std::memcpy(header + 8, &kSnapshotFormat, 4);
  std::memcpy(header + 12, &checksum, 4);
  std::memcpy(header + 16, &length, 8);
}

absl::StatusOr<DecodedSnapshot> DecodeSnapshot(std::string_view bytes) {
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
  DecodedSnapshot d;
  SnapshotHeader& h = d.header;
  uint32_t name_size = 0;
  uint64_t writer_count = 0;
  if (!r.Get(&name_size) || name_size > r.left()) return NotASnapshot("cut short");
  h.env_name.resize(name_size);
  if (!r.Take(h.env_name.data(), name_size) || !r.Get(&h.observation_size) || !r.Get(&h.action_size) ||
      !r.Get(&h.capacity) || !r.Get(&h.size) || !r.Get(&h.next) || !r.Get(&h.inserted) || !r.Get(&h.sampled) ||
      !r.Get(&h.rejected_chunks) || !r.Get(&h.random) || !r.Get(&writer_count)) {
    return NotASnapshot("cut short");
  }
  if (h.observation_size < 1 || h.action_size < 1 || h.size < 0 || h.size > h.capacity || h.next < 0 ||
      h.next >= h.capacity || (h.size < h.capacity && h.next != h.size) || h.inserted < h.size || h.sampled < 0 ||
      h.rejected_chunks < 0) {
    return NotASnapshot(fmt::format("inconsistent counts (size {}, next {}, inserted {}, sampled {}, writers {})",
                                    h.size, h.next, h.inserted, h.sampled, writer_count));
  }
  for (uint64_t k = 0; k < writer_count; ++k) {
    SnapshotWriter p;
    if (!r.Get(&p.writer) || !r.Get(&p.sequence) || !r.Get(&p.rows) || !r.Get(&p.touched)) {
      return NotASnapshot("cut short");
    }
    h.writers.push_back(p);
  }
  d.rows.observation_size = h.observation_size;
  d.rows.action_size = h.action_size;
  // Each row takes at least this many bytes: a size the payload cannot hold is cut short before any allocation.
  const uint64_t row_bytes = (2 * static_cast<uint64_t>(h.observation_size) + h.action_size + 1) * sizeof(float) +
                             sizeof(uint8_t) + sizeof(int64_t);
  if (static_cast<uint64_t>(h.size) > r.left() / row_bytes) return NotASnapshot("cut short");
  d.rows.Resize(h.size);
  if (!r.Take(d.rows.observations.data(), d.rows.observations.size()) ||
      !r.Take(d.rows.actions.data(), d.rows.actions.size()) || !r.Take(d.rows.rewards.data(), d.rows.rewards.size()) ||
      !r.Take(d.rows.next_observations.data(), d.rows.next_observations.size()) ||
      !r.Take(d.rows.terminated.data(), d.rows.terminated.size()) ||
      !r.Take(d.rows.versions.data(), d.rows.versions.size())) {
    return NotASnapshot("cut short");
  }
  if (r.left() != 0) return NotASnapshot(fmt::format("{} bytes left over", r.left()));
  return d;
}

}  // namespace desac::replay
