// desac-actor: `desac actor` alone, in a binary that does not load LibTorch
// (loading it is most of an actor's memory: docs/BENCHMARKS.md). Takes the
// actor's flags directly: `desac-actor --learner HOST:PORT --replay HOST:PORT`.
#include <vector>

#include "cli/app.h"

int main(int argc, char** argv) {
  std::vector<char*> args{argv[0], const_cast<char*>("actor")};
  args.insert(args.end(), argv + 1, argv + argc);
  return desac::cli::RunApp(static_cast<int>(args.size()), args.data(), {desac::cli::AddActorCommand});
}
