#include "model/checkpoint_file.h"

#include <sys/stat.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string_view>
#include <vector>

#include "fmt/format.h"

namespace desac::model {
namespace {

constexpr uint32_t kLocalHeader = 0x04034b50, kDataDescriptor = 0x08074b50, kCentralHeader = 0x02014b50,
                   kEnd = 0x06054b50, kEnd64 = 0x06064b50, kEnd64Locator = 0x07064b50;
constexpr uint16_t kZip64Extra = 0x0001;
constexpr uint16_t kStored = 0, kDeflated = 8;  // torch deflates its code entries, stores the rest
constexpr uint16_t kDescriptorFlag = 1u << 3;   // CRC and sizes follow the data
// torch's writer pads each local header's extra field to align the data:
// an "FB" record filled with 'Z'.
constexpr uint16_t kPaddingExtra = 0x4246;  // "FB"

// Little-endian reads that fail past the end instead of reading beyond it.
class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}
  bool Has(uint64_t at, uint64_t n) const { return at <= bytes_.size() && n <= bytes_.size() - at; }
  uint64_t Uint(uint64_t at, int n) const {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = v << 8 | static_cast<uint8_t>(bytes_[at + i]);
    return v;
  }
  std::string_view View(uint64_t at, uint64_t n) const { return bytes_.substr(at, n); }
  uint64_t size() const { return bytes_.size(); }

 private:
  std::string_view bytes_;
};

struct Entry {
  std::string name;
  uint16_t version_needed = 0, flags = 0, method = 0, time = 0, date = 0;
  // Fields nothing reads, the same in every entry a writer makes.
  uint16_t made_by = 0, internal_attributes = 0;
  uint32_t external_attributes = 0;
  uint32_t crc = 0;
  uint64_t compressed = 0, uncompressed = 0, local_offset = 0;
  bool zip64 = false;
};

// The reasons are short: the caller adds the file's name.
struct Damage {
  std::string what;
};

// The central directory's entries; where it starts and ends.
std::vector<Entry> ReadCentralDirectory(const Reader& r, uint64_t* cd_begin, uint64_t* tail_begin, Damage* damage) {
  // The end record has no comment in torch's files: it is the last 22 bytes.
  const uint64_t end = r.size() >= 22 ? r.size() - 22 : 0;
  if (r.size() < 22 || r.Uint(end, 4) != kEnd) {
    damage->what = "no zip end record in its last 22 bytes (not a checkpoint, or cut short)";
    return {};
  }
  if (r.Uint(end + 20, 2) != 0 || r.Uint(end + 4, 2) != 0 || r.Uint(end + 6, 2) != 0 ||
      r.Uint(end + 8, 2) != r.Uint(end + 10, 2)) {
    damage->what = "a zip end record of a split archive or with a comment";
    return {};
  }
  uint64_t entries = r.Uint(end + 10, 2), cd_size = r.Uint(end + 12, 4), cd_offset = r.Uint(end + 16, 4);
  *tail_begin = end;
  if (end >= 20 && r.Uint(end - 20, 4) == kEnd64Locator) {
    const uint64_t locator = end - 20, record = r.Uint(locator + 8, 8);
    if (r.Uint(locator + 4, 4) != 0 || r.Uint(locator + 16, 4) != 1 || !r.Has(record, 56) ||
        r.Uint(record, 4) != kEnd64 || record + 12 + r.Uint(record + 4, 8) != locator) {
      damage->what = "a damaged zip64 end record";
      return {};
    }
    const uint64_t entries64 = r.Uint(record + 32, 8), size64 = r.Uint(record + 40, 8),
                   offset64 = r.Uint(record + 48, 8);
    if (r.Uint(record + 16, 4) != 0 || r.Uint(record + 20, 4) != 0 || r.Uint(record + 14, 2) != 45 ||
        r.Uint(record + 24, 8) != entries64 || (entries != 0xffff && entries != entries64) ||
        (cd_size != 0xffffffff && cd_size != size64) || (cd_offset != 0xffffffff && cd_offset != offset64)) {
      damage->what = "zip64 and zip end records that disagree";
      return {};
    }
    entries = entries64, cd_size = size64, cd_offset = offset64;
    *tail_begin = record;
  } else if (r.Uint(end + 8, 2) != entries) {
    damage->what = "a zip end record that disagrees with itself";
    return {};
  }
  if (cd_offset + cd_size != *tail_begin) {
    damage->what = "a central directory that does not end where the end records begin";
    return {};
  }
  *cd_begin = cd_offset;
  std::vector<Entry> out;
  uint64_t at = cd_offset;
  for (uint64_t i = 0; i < entries; ++i) {
    if (!r.Has(at, 46) || r.Uint(at, 4) != kCentralHeader) {
      damage->what = fmt::format("central directory entry {} is damaged", i);
      return {};
    }
    Entry e;
    e.made_by = r.Uint(at + 4, 2);
    e.internal_attributes = r.Uint(at + 36, 2);
    e.external_attributes = r.Uint(at + 38, 4);
    e.version_needed = r.Uint(at + 6, 2);
    e.flags = r.Uint(at + 8, 2);
    e.method = r.Uint(at + 10, 2);
    e.time = r.Uint(at + 12, 2);
    e.date = r.Uint(at + 14, 2);
    e.crc = r.Uint(at + 16, 4);
    e.compressed = r.Uint(at + 20, 4);
    e.uncompressed = r.Uint(at + 24, 4);
    const uint64_t name_len = r.Uint(at + 28, 2), extra_len = r.Uint(at + 30, 2), comment_len = r.Uint(at + 32, 2);
    e.local_offset = r.Uint(at + 42, 4);
    if (r.Uint(at + 34, 2) != 0 || comment_len != 0 || !r.Has(at + 46, name_len + extra_len)) {
      damage->what = fmt::format("central directory entry {} is damaged", i);
      return {};
    }
    e.name = std::string(r.View(at + 46, name_len));
    // A zip64 extra holds, in this order, the fields the header marks 0xffffffff.
    for (uint64_t x = at + 46 + name_len, x_end = x + extra_len; x < x_end;) {
      if (x + 4 > x_end) {
        damage->what = fmt::format("entry '{}' has a damaged extra field", e.name);
        return {};
      }
      const uint64_t id = r.Uint(x, 2), len = r.Uint(x + 2, 2);
      if (id != kZip64Extra || x + 4 + len > x_end) {
        damage->what = fmt::format("entry '{}' has an unexpected extra field", e.name);
        return {};
      }
      uint64_t f = x + 4;
      for (uint64_t* field : {&e.uncompressed, &e.compressed, &e.local_offset}) {
        if (*field != 0xffffffff) continue;
        if (f + 8 > x + 4 + len) {
          damage->what = fmt::format("entry '{}' has a damaged zip64 field", e.name);
          return {};
        }
        *field = r.Uint(f, 8);
        f += 8;
      }
      e.zip64 = true;
      x += 4 + len;
    }
    out.push_back(std::move(e));
    at += 46 + name_len + extra_len;
  }
  if (at != *tail_begin) {
    damage->what = "a central directory with bytes after its last entry";
    return {};
  }
  return out;
}

// Raw deflate data to exactly `size` bytes; false if it does not inflate to that.
bool Inflate(std::string_view in, uint64_t size, std::string* out) {
  if (size > (uint64_t{1} << 32)) return false;
  out->assign(size, '\0');
  z_stream z{};
  if (inflateInit2(&z, -MAX_WBITS) != Z_OK) return false;
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  z.avail_in = static_cast<uInt>(in.size());
  z.next_out = reinterpret_cast<Bytef*>(out->data());
  z.avail_out = static_cast<uInt>(size);
  const int rc = inflate(&z, Z_FINISH);
  const bool whole = rc == Z_STREAM_END && z.total_out == size && z.avail_in == 0;
  inflateEnd(&z);
  return whole;
}

// Checks one entry's local header, padding, data and descriptor; the offset
// just after them.
uint64_t CheckEntry(const Reader& r, const Entry& e, Damage* damage) {
  const uint64_t at = e.local_offset;
  const auto fail = [&](const std::string& what) {
    damage->what = fmt::format("entry '{}': {}", e.name, what);
    return uint64_t{0};
  };
  if (!r.Has(at, 30) || r.Uint(at, 4) != kLocalHeader) return fail("no local header where the directory says");
  if (r.Uint(at + 4, 2) != e.version_needed || r.Uint(at + 6, 2) != e.flags || r.Uint(at + 8, 2) != e.method ||
      r.Uint(at + 10, 2) != e.time || r.Uint(at + 12, 2) != e.date) {
    return fail("its local header disagrees with the central directory");
  }
  if (e.method != kStored && e.method != kDeflated) return fail(fmt::format("compression method {}", e.method));
  if (e.method == kStored && e.compressed != e.uncompressed) return fail("stored, with two different sizes");
  const uint64_t name_len = r.Uint(at + 26, 2), extra_len = r.Uint(at + 28, 2);
  if (!r.Has(at + 30, name_len + extra_len) || r.View(at + 30, name_len) != e.name) {
    return fail("its local header names another entry");
  }
  const bool descriptor = (e.flags & kDescriptorFlag) != 0;
  const uint64_t crc = r.Uint(at + 14, 4), csize = r.Uint(at + 18, 4), usize = r.Uint(at + 22, 4);
  if (descriptor ? (crc != 0 || csize != 0 || usize != 0)
                 : (crc != e.crc || (csize != e.compressed && csize != 0xffffffff) ||
                    (usize != e.uncompressed && usize != 0xffffffff))) {
    return fail("its local header's CRC or sizes disagree with the central directory");
  }
  for (uint64_t x = at + 30 + name_len, x_end = x + extra_len; x < x_end;) {
    if (x + 4 > x_end) return fail("a damaged local extra field");
    const uint64_t id = r.Uint(x, 2), len = r.Uint(x + 2, 2);
    if (x + 4 + len > x_end) return fail("a damaged local extra field");
    if (id == kPaddingExtra) {
      const std::string_view pad = r.View(x + 4, len);
      if (std::any_of(pad.begin(), pad.end(), [](char c) { return c != 'Z'; })) return fail("damaged padding");
    } else if (id != kZip64Extra) {
      return fail("an unexpected local extra field");
    }
    x += 4 + len;
  }
  const uint64_t data = at + 30 + name_len + extra_len;
  if (!r.Has(data, e.compressed)) return fail("its data runs past the end of the file");
  std::string inflated;
  std::string_view bytes = r.View(data, e.compressed);
  if (e.method == kDeflated) {
    if (!Inflate(bytes, e.uncompressed, &inflated)) return fail("its compressed data does not inflate to its size");
    bytes = inflated;
  }
  uLong computed = crc32(0L, Z_NULL, 0);
  for (uint64_t done = 0; done < bytes.size();) {
    const uInt n = static_cast<uInt>(std::min<uint64_t>(bytes.size() - done, 1u << 30));
    computed = crc32(computed, reinterpret_cast<const Bytef*>(bytes.data() + done), n);
    done += n;
  }
  if (computed != e.crc)
    return fail(fmt::format("its data's CRC-32 is {:08x}, the archive records {:08x}", computed, e.crc));
  uint64_t next = data + e.compressed;
  if (descriptor) {
    const int size_bytes = e.zip64 ? 8 : 4;
    if (r.Has(next, 4) && r.Uint(next, 4) == kDataDescriptor) next += 4;
    if (!r.Has(next, 4 + 2 * size_bytes) || r.Uint(next, 4) != e.crc || r.Uint(next + 4, size_bytes) != e.compressed ||
        r.Uint(next + 4 + size_bytes, size_bytes) != e.uncompressed) {
      return fail("its data descriptor disagrees with the central directory");
    }
    next += 4 + 2 * size_bytes;
  }
  return next;
}

}  // namespace

absl::Status VerifyCheckpointFile(const std::string& path) {
  const auto refuse = [&](const std::string& why) {
    return absl::InvalidArgumentError(fmt::format("cannot use checkpoint '{}': {}", path, why));
  };
  struct stat info {};
  if (stat(path.c_str(), &info) != 0) {
    if (errno == ENOENT) return absl::NotFoundError(fmt::format("checkpoint '{}' not found", path));
    return refuse(std::strerror(errno));
  }
  if (S_ISDIR(info.st_mode)) return refuse("it is a directory");
  if (!S_ISREG(info.st_mode)) return refuse("it is not a regular file (a device, a pipe or a socket)");
  std::ifstream in(path, std::ios::binary);
  if (!in) return refuse(fmt::format("cannot open it: {}", std::strerror(errno)));
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return refuse(fmt::format("cannot read it: {}", std::strerror(errno)));
  if (bytes.empty()) return refuse("it is empty");
  const Reader r(bytes);
  Damage damage;
  uint64_t cd_begin = 0, tail_begin = 0;
  std::vector<Entry> entries = ReadCentralDirectory(r, &cd_begin, &tail_begin, &damage);
  if (!damage.what.empty()) return refuse(damage.what);
  if (entries.empty()) return refuse("an archive with no entries");
  for (const Entry& e : entries) {
    if (e.made_by != entries[0].made_by || e.internal_attributes != entries[0].internal_attributes ||
        e.external_attributes != entries[0].external_attributes) {
      return refuse(fmt::format("entry '{}' has a central directory header unlike the others", e.name));
    }
  }
  std::sort(entries.begin(), entries.end(),
            [](const Entry& a, const Entry& b) { return a.local_offset < b.local_offset; });
  // The entries must tile the file from its first byte to the directory.
  uint64_t expected = 0;
  for (const Entry& e : entries) {
    if (e.local_offset != expected) return refuse(fmt::format("bytes before entry '{}' that no entry holds", e.name));
    expected = CheckEntry(r, e, &damage);
    if (!damage.what.empty()) return refuse(damage.what);
  }
  if (expected != cd_begin) return refuse("bytes between the last entry and the central directory");
  return absl::OkStatus();
}

}  // namespace desac::model
