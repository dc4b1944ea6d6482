// A file's whole contents ("" if it cannot be read), for tests.
#pragma once

#include <fstream>
#include <sstream>
#include <string>

namespace desac::testing {

inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace desac::testing
