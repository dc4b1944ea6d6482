// desac-replay: `desac replay` alone, in a binary that does not load LibTorch
// (the replay never trains; LibTorch was most of its memory:
// docs/BENCHMARKS.md). Takes the replay's flags directly:
// `desac-replay --listen HOST:PORT [--preset fast] ...`.
#include <vector>

#include "cli/app.h"
#include "cli/command.h"

int main(int argc, char** argv) {
  std::vector<char*> args{argv[0], const_cast<char*>("replay")};
  args.insert(args.end(), argv + 1, argv + argc);
  return desac::cli::RunApp(static_cast<int>(args.size()), args.data(), {desac::cli::AddReplayCommand});
}
