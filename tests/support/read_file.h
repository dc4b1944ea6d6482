// A file's whole contents ("" if it cannot be read), for tests.
#pragma once

#include <string>

#include "common/durable_file.h"

namespace desac::testing {

inline std::string ReadFile(const std::string& path) { return common::ReadWholeFile(path).value_or(""); }

}  // namespace desac::testing
