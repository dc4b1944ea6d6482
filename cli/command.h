// The subcommands of the `desac` binary. Each Add*Command registers its flags
// on the parent app and returns what runs it once the command line is parsed.
// Flags are parsed here only; libraries take options structs.
#pragma once

#include <functional>
#include <string_view>

#include "CLI/CLI.hpp"
#include "absl/status/status.h"

namespace desac::cli {

// Exit codes shared by every subcommand.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;  // the work itself failed
inline constexpr int kExitUsage = 2;    // a wrong flag, value or file

struct Subcommand {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

Subcommand AddEnvCommand(CLI::App& parent);
Subcommand AddTrainCommand(CLI::App& parent);
Subcommand AddEvalCommand(CLI::App& parent);
Subcommand AddPlotCommand(CLI::App& parent);
Subcommand AddExportCommand(CLI::App& parent);
Subcommand AddReplayCommand(CLI::App& parent);
Subcommand AddLearnerCommand(CLI::App& parent);
Subcommand AddActorCommand(CLI::App& parent);
Subcommand AddStatusCommand(CLI::App& parent);
Subcommand AddCompareCommand(CLI::App& parent);
Subcommand AddEndpointCommand(CLI::App& parent);
Subcommand AddPermutationCommand(CLI::App& parent);
Subcommand AddDashboardCommand(CLI::App& parent);

// Prints "desac COMMAND: error: MESSAGE" as one line on stderr and returns the
// exit code for it: kExitUsage for InvalidArgument and NotFound (a wrong flag,
// value or file), kExitFailure otherwise.
int ReportError(std::string_view command, const absl::Status& status);

}  // namespace desac::cli
