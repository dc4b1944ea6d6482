#include "cli/gnuplot.h"

#include <spawn.h>
#include <sys/wait.h>

#include <fstream>
#include <iostream>

#include "fmt/format.h"

extern char** environ;

namespace desac::cli {
namespace {

absl::Status RunGnuplot(const std::string& script) {
  std::string gnuplot = "gnuplot", path = script;
  char* argv[] = {gnuplot.data(), path.data(), nullptr};
  pid_t pid;
  if (posix_spawnp(&pid, "gnuplot", nullptr, nullptr, argv, environ) != 0) {
    return absl::UnavailableError("gnuplot not found: install the Debian package gnuplot-nox");
  }
  int status = 0;
  waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return absl::InternalError(fmt::format("gnuplot failed on '{}'", script));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Draw(const std::string& out, const std::string& body, int width, int height) {
  const std::string script = out + ".gp";
  std::ofstream(script) << fmt::format("set terminal pngcairo size {},{} font 'Sans,11'\nset output '{}'\n", width,
                                       height, out)
                        << body;
  if (auto s = RunGnuplot(script); !s.ok()) return s;
  std::cout << "wrote " << out << " (data and script beside it)\n";
  return absl::OkStatus();
}

}  // namespace desac::cli
