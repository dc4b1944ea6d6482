// The code a binary was built from, for the provenance a run records
// (config.json) and `desac --version`.
#pragma once

namespace desac::common {

struct BuildInfo {
  // The checkout's commit at build time; "unknown" outside a git checkout.
  const char* commit;
  // 1: tracked files differed from the commit (untracked ones are not
  // looked at); 0: they did not; -1: unknown.
  int dirty;
  const char* compiler;  // "GCC 12.2.0"
};

const BuildInfo& Build();

}  // namespace desac::common
