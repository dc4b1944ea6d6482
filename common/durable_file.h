// Files that survive a crash, a kill or a full disk: written whole to a
// temporary beside the target, flushed to the device, renamed over the
// target, and the directory flushed. On any error the target is untouched,
// the temporary is gone and the error says what failed where.
#pragma once

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace desac::common {

// The temporary of `path` while it is being written.
std::string TemporaryOf(const std::string& path);

// Unavailable (with errno's text) if any step fails.
absl::Status WriteFileDurably(const std::string& path, std::string_view bytes);
// The same without the flushes: whole or not at all after a crash of the
// process, but not after one of the machine. For files written every second.
absl::Status WriteFileAtomically(const std::string& path, std::string_view bytes);
// The bytes of `path`: NotFound if it cannot be opened, Unavailable if reading fails.
absl::StatusOr<std::string> ReadWholeFile(const std::string& path);
// `to` := the bytes of `from`, durably. NotFound if `from` is missing.
absl::Status CopyFileDurably(const std::string& from, const std::string& to);
// Removes the temporaries a crash left in `dir` (not its subfolders); how many.
int RemoveStaleTemporaries(const std::string& dir);

}  // namespace desac::common
