// --log-level and --log-format: how every command logs (spdlog, on stdout).
// A command's result (a table, JSON, --print-config) is printed, not logged.
#pragma once

#include <string>

#include "CLI/CLI.hpp"

namespace desac::cli {

struct LogFlags {
  std::string level = "info";
  std::string format = "text";
};

// On the root app; given before or after the subcommand.
void AddLogFlags(CLI::App* app, LogFlags* flags);
// text: "[2026-12-15 17:00:00.000] [info] message"; json: one object per
// line, {"time": "...Z", "level": "info", "message": "..."}. gRPC's own log
// lines go there too, at debug.
void ConfigureLogging(const LogFlags& flags);

}  // namespace desac::cli
