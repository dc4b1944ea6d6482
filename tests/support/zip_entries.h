// A test's own reading of a checkpoint's zip archive (LibTorch writes its
// entries stored, uncompressed): each entry's data, and rewriting bytes inside
// entries with their CRC-32s set to match, so that a forged file passes the
// byte check and only what it says is wrong.
#pragma once

#include <zlib.h>

#include <cstdint>
#include <string>
#include <vector>

namespace desac::testing {

// Little-endian fields of the archive.
inline uint64_t Le(const std::string& b, size_t at, int n) {
  uint64_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = v << 8 | static_cast<uint8_t>(b[at + i]);
  return v;
}
inline void PutLe32(std::string& b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = static_cast<char>(v >> (8 * i));
}

struct ZipEntry {
  size_t data = 0, size = 0;  // where its bytes are
  size_t central_crc = 0;     // where the central directory keeps its CRC-32
  bool stored = false;        // uncompressed
};

inline std::vector<ZipEntry> ZipEntries(const std::string& zip) {
  const size_t end = zip.size() - 22;
  size_t cd = Le(zip, end + 16, 4);
  std::vector<ZipEntry> entries;
  for (uint64_t i = 0, n = Le(zip, end + 10, 2); i < n; ++i) {
    const uint64_t local = Le(zip, cd + 42, 4);
    ZipEntry e;
    e.stored = Le(zip, cd + 10, 2) == 0;
    e.size = Le(zip, cd + 20, 4);
    e.central_crc = cd + 16;
    e.data = local + 30 + Le(zip, local + 26, 2) + Le(zip, local + 28, 2);
    entries.push_back(e);
    cd += 46 + Le(zip, cd + 28, 2) + Le(zip, cd + 30, 2) + Le(zip, cd + 32, 2);
  }
  return entries;
}

// Sets the entry's CRC-32 (central directory and data descriptor) to its bytes'.
inline void FixCrc(std::string& zip, const ZipEntry& e) {
  const uint32_t crc = crc32(0, reinterpret_cast<const Bytef*>(&zip[e.data]), static_cast<uInt>(e.size));
  PutLe32(zip, e.central_crc, crc);
  const size_t descriptor = e.data + e.size + (Le(zip, e.data + e.size, 4) == 0x08074b50 ? 4 : 0);
  PutLe32(zip, descriptor, crc);
}

// Replaces every `from` inside a stored entry by `to` (the same length) and
// fixes those entries' CRCs; returns how many it replaced.
inline int ReplaceInEntries(std::string& zip, const std::string& from, const std::string& to) {
  int replaced = 0;
  for (const ZipEntry& e : ZipEntries(zip)) {
    if (!e.stored) continue;
    bool changed = false;
    for (size_t at = zip.find(from, e.data); at != std::string::npos && at + from.size() <= e.data + e.size;
         at = zip.find(from, at + 1)) {
      zip.replace(at, to.size(), to);
      changed = true;
      ++replaced;
    }
    if (changed) FixCrc(zip, e);
  }
  return replaced;
}

}  // namespace desac::testing
