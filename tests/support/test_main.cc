// The main of every test binary: each test process gets its own temporary
// directory (TEST_TMPDIR, which ::testing::TempDir() returns), so the tests
// that ctest runs side by side, or two checkouts testing at once, never share
// a file; it is removed when the tests end. Where TEST_TMPDIR is set already,
// that directory is used as it is.
#include <stdlib.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>

#include "gtest/gtest.h"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  // Set already: a death test's re-executed child (it shares its parent's
  // directory, which the parent removes), or the caller's choice.
  if (const char* set = getenv("TEST_TMPDIR"); set != nullptr && set[0] != '\0') return RUN_ALL_TESTS();
  std::string dir = (std::filesystem::temp_directory_path() / "desac-test-XXXXXX").string();
  if (mkdtemp(dir.data()) == nullptr) {
    std::perror(("test main: cannot create " + dir).c_str());
    return 1;
  }
  setenv("TEST_TMPDIR", dir.c_str(), 1);
  const int failed = RUN_ALL_TESTS();
  std::error_code ignored;
  std::filesystem::remove_all(dir, ignored);
  return failed;
}
