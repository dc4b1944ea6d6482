// The command line of a desac binary: the root app with its --version and
// --log-* flags, one subcommand run per invocation, parse errors as one line.
#pragma once

#include <functional>
#include <vector>

#include "cli/command.h"

namespace desac::cli {

// Registers `commands` on the root app, parses argv and runs the subcommand given.
int RunApp(int argc, char** argv, const std::vector<std::function<Subcommand(CLI::App&)>>& commands);

}  // namespace desac::cli
