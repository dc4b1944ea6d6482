#include "cli/app.h"

#include <cstdlib>
#include <exception>
#include <iostream>
#include <string>

#include "cli/logging.h"
#include "common/build_info.h"
#include "common/error_text.h"
#include "fmt/format.h"
#include "rpc/auth.h"

namespace desac::cli {

int ReportError(std::string_view command, const absl::Status& status) {
  std::cerr << "desac " << command << ": error: " << status.message() << "\n";
  // A file that is missing is as unusable as one that is wrong: one exit code.
  const bool usage =
      status.code() == absl::StatusCode::kInvalidArgument || status.code() == absl::StatusCode::kNotFound;
  return usage ? kExitUsage : kExitFailure;
}

namespace {

// The command's name for error lines ("desac learner"); set once the command line is parsed.
std::string& CommandName() {
  static std::string name = "desac";
  return name;
}

std::string CommandPath(const CLI::App& app) {
  std::string path = "desac";
  for (const CLI::App* sub : app.get_subcommands()) path += " " + sub->get_name();
  return path;
}

// An exception that no code caught, on any thread: its first line (never
// LibTorch's stack frames) under the command's name, and a failure exit
// without the core dump of std::abort.
[[noreturn]] void ReportUncaught() {
  std::string what = "an unknown exception";
  if (const std::exception_ptr e = std::current_exception()) {
    try {
      std::rethrow_exception(e);
    } catch (const std::exception& x) {
      what = common::FirstLine(x.what());
    } catch (...) {
    }
  }
  std::cerr << CommandName() << ": error: uncaught exception: " << what << "\n";
  std::_Exit(kExitFailure);
}

}  // namespace

int RunApp(int argc, char** argv, const std::vector<std::function<Subcommand(CLI::App&)>>& adders) {
  std::set_terminate(ReportUncaught);
  rpc::PollReconnectsPromptly();
  CLI::App app{"DESAC: distributional ensemble soft actor-critic for the radar-avoidance task", "desac"};
  const common::BuildInfo& build = common::Build();
  app.set_version_flag("--version", fmt::format("desac 0.1.0 (commit {}{}, {})", build.commit,
                                                build.dirty == 1 ? ", tracked files changed" : "", build.compiler));
  LogFlags log;
  AddLogFlags(&app, &log);
  app.fallthrough();  // --log-* after the subcommand too
  app.require_subcommand(1);
  std::vector<Subcommand> commands;
  for (const auto& add : adders) commands.push_back(add(app));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    const std::string where = CommandPath(app);
    std::cerr << where << ": error: " << e.what() << " (see " << where << " --help)\n";
    return kExitUsage;
  }
  ConfigureLogging(log);
  CommandName() = CommandPath(app);
  for (const Subcommand& command : commands) {
    if (!command.app->parsed()) continue;
    try {
      return command.run();
    } catch (const std::exception& e) {
      // What reached here was not turned into a status where it happened.
      std::cerr << CommandName() << ": error: " << common::FirstLine(e.what()) << "\n";
      return kExitFailure;
    }
  }
  return kExitUsage;  // unreachable: require_subcommand(1)
}

}  // namespace desac::cli
