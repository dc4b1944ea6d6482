// The line of an exception's text that a command prints. LibTorch's what()
// appends its C++ stack frames ("Exception raised from ..."), and Python's
// tracebacks and protobuf's context follow their message on later lines: the
// first line says what went wrong, the caller adds what it was doing.
#pragma once

#include <string>
#include <string_view>

namespace desac::common {

inline std::string FirstLine(std::string_view text) { return std::string(text.substr(0, text.find('\n'))); }

}  // namespace desac::common
