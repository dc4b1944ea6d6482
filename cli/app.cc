#include "cli/app.h"

#include <iostream>
#include <string>

#include "cli/logging.h"

namespace desac::cli {

int ReportError(std::string_view command, const absl::Status& status) {
  std::cerr << "desac " << command << ": error: " << status.message() << "\n";
  // A file that is missing is as unusable as one that is wrong: one exit code.
  const bool usage =
      status.code() == absl::StatusCode::kInvalidArgument || status.code() == absl::StatusCode::kNotFound;
  return usage ? kExitUsage : kExitFailure;
}

int RunApp(int argc, char** argv, const std::vector<std::function<Subcommand(CLI::App&)>>& adders) {
  CLI::App app{"DESAC: distributional ensemble soft actor-critic for the radar-avoidance task", "desac"};
  app.set_version_flag("--version", "desac 0.1.0");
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
    std::string where = "desac";
    for (const CLI::App* sub : app.get_subcommands()) where += " " + sub->get_name();
    std::cerr << where << ": error: " << e.what() << " (see " << where << " --help)\n";
    return kExitUsage;
  }
  ConfigureLogging(log);
  for (const Subcommand& command : commands) {
    if (command.app->parsed()) return command.run();
  }
  return kExitUsage;  // unreachable: require_subcommand(1)
}

}  // namespace desac::cli
