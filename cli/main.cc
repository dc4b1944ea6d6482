// desac: the project's binary with every subcommand; see `desac --help`.
#include "cli/app.h"

int main(int argc, char** argv) {
  using namespace desac::cli;
  return RunApp(argc, argv,
                {AddTrainCommand, AddEvalCommand, AddEnvCommand, AddPlotCommand, AddExportCommand, AddReplayCommand,
                 AddLearnerCommand, AddActorCommand, AddStatusCommand, AddCompareCommand, AddEndpointCommand,
                 AddPermutationCommand, AddDashboardCommand});
}
