// desac-status: `desac status` alone, in a binary that does not load
// LibTorch, for health checks and operators' shells next to the torch-free
// replay and actors. Takes the status flags directly:
// `desac-status --learner HOST:PORT [--replay HOST:PORT] [--json]`.
#include <vector>

#include "cli/app.h"
#include "cli/command.h"

int main(int argc, char** argv) {
  std::vector<char*> args{argv[0], const_cast<char*>("status")};
  args.insert(args.end(), argv + 1, argv + argc);
  return desac::cli::RunApp(static_cast<int>(args.size()), args.data(), {desac::cli::AddStatusCommand});
}
