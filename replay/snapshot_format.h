// The bytes of a replay snapshot, apart from the buffer that takes and
// restores one (as Reverb keeps its checkpointer apart from its table): a
// header (magic, format version, CRC-32 of the payload, payload length),
// then the environment's name and sizes, the capacity and counts, the
// sampling stream's state, the writers' positions and the filled rows,
// little-endian byte images. Decoding checks the bytes themselves; whether a
// snapshot suits a given buffer (its environment, capacity, bounds) is the
// buffer's to check.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/random.h"
#include "replay/transitions.h"

namespace desac::replay {

// Where a writer's stream stands: chunk `sequence` has `rows` rows in;
// `touched` is the inserted count at its last row.
struct SnapshotWriter {
  uint64_t writer = 0;
  int64_t sequence = 0, rows = 0, touched = 0;
};

// Everything but the rows, which are written from the buffer's storage
// directly (a full buffer is not copied to be snapshotted).
struct SnapshotHeader {
  std::string env_name;
  int32_t observation_size = 0, action_size = 0;
  int64_t capacity = 0, size = 0, next = 0, inserted = 0, sampled = 0, rejected_chunks = 0;
  common::Xoshiro128State random{};
  std::vector<SnapshotWriter> writers;  // in ascending writer order
};

// The snapshot of `header` and rows [0, header.size) of `storage`, its
// checksum not yet written: SealSnapshot writes it, reading every byte, so a
// buffer encodes under its lock and seals after releasing it.
std::string EncodeSnapshot(const SnapshotHeader& header, const Transitions& storage);
void SealSnapshot(std::string* bytes);

struct DecodedSnapshot {
  SnapshotHeader header;
  Transitions rows;  // header.size rows of the snapshot's environment sizes
};

// InvalidArgument ("not a usable replay snapshot: ...") if the bytes have no
// header, another format version, a length or checksum that disagrees, are
// cut short or have bytes left over, or counts that contradict each other.
absl::StatusOr<DecodedSnapshot> DecodeSnapshot(std::string_view bytes);

}  // namespace desac::replay
