// Whether a file is a checkpoint whose bytes are as they were written, before
// torch reads it: torch's loader checks no CRC, so changed bytes would load as
// changed weights (a NaN, an evaluation of -nan). No torch here.
#pragma once

#include <string>

#include "absl/status/status.h"

namespace desac::model {

// OK if `path` is a regular, readable file that is a whole, unchanged zip
// archive of the kind torch writes: every entry stored uncompressed with its
// data's CRC-32 as recorded, local headers agreeing with the central
// directory, torch's alignment padding intact, and every byte of the file
// accounted for (no gap, nothing after the end record). NotFound if there is
// no such file; otherwise InvalidArgument naming the file and what is wrong
// with it (a directory or device, unreadable and why, not a checkpoint, or
// damaged at which entry). `desac` exits 2 for both.
absl::Status VerifyCheckpointFile(const std::string& path);

}  // namespace desac::model
