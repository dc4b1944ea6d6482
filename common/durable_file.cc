#include "common/durable_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "fmt/format.h"

namespace desac::common {
namespace {

constexpr std::string_view kSuffix = ".tmp";

absl::Status Failed(const char* what, const std::string& path, int error) {
  return absl::UnavailableError(fmt::format("cannot {} '{}': {}", what, path, std::strerror(error)));
}

absl::Status WriteAll(int fd, std::string_view bytes, const std::string& path) {
  while (!bytes.empty()) {
    const ssize_t n = write(fd, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return Failed("write", path, errno);
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return absl::OkStatus();
}

// fsync of the directory that holds `path`, so that a rename in it survives
// a power loss.
absl::Status SyncDirectoryOf(const std::string& path) {
  std::string dir = std::filesystem::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  const int fd = open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return Failed("open directory", dir, errno);
  const int rc = fsync(fd);
  const int error = errno;
  close(fd);
  return rc == 0 ? absl::OkStatus() : Failed("flush directory", dir, error);
}

absl::Status Replace(const std::string& path, std::string_view bytes, bool sync) {
  const std::string tmp = TemporaryOf(path);
  const int fd = open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Failed("create", tmp, errno);
  absl::Status status = WriteAll(fd, bytes, tmp);
  if (status.ok() && sync && fsync(fd) != 0) status = Failed("flush", tmp, errno);
  if (close(fd) != 0 && status.ok()) status = Failed("close", tmp, errno);
  if (status.ok() && rename(tmp.c_str(), path.c_str()) != 0) status = Failed("rename onto", path, errno);
  if (!status.ok()) {
    unlink(tmp.c_str());
    return status;
  }
  return sync ? SyncDirectoryOf(path) : absl::OkStatus();
}

}  // namespace

std::string TemporaryOf(const std::string& path) { return path + std::string(kSuffix); }

absl::Status WriteFileDurably(const std::string& path, std::string_view bytes) {
  return Replace(path, bytes, /*sync=*/true);
}

absl::Status WriteFileAtomically(const std::string& path, std::string_view bytes) {
  return Replace(path, bytes, /*sync=*/false);
}

absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(fmt::format("cannot read '{}'", path));
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (!in.good() && !in.eof()) return absl::UnavailableError(fmt::format("cannot read '{}'", path));
  return bytes.str();
}

absl::Status CopyFileDurably(const std::string& from, const std::string& to) {
  absl::StatusOr<std::string> bytes = ReadWholeFile(from);
  if (!bytes.ok()) return bytes.status();
  return WriteFileDurably(to, *bytes);
}

int RemoveStaleTemporaries(const std::string& dir) {
  std::error_code ec;
  int removed = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > kSuffix.size() && name.compare(name.size() - kSuffix.size(), kSuffix.size(), kSuffix) == 0 &&
        std::filesystem::remove(entry.path(), ec)) {
      ++removed;
    }
  }
  return removed;
}

}  // namespace desac::common
