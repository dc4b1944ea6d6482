// --dashboard-listen: the live dashboard of a command that trains
// (rpc/dashboard.h), beside its metrics endpoint.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "cli/metrics_flag.h"
#include "rpc/dashboard.h"

namespace desac::cli {

inline void AddDashboardFlag(CLI::App* app, std::string* listen) {
  app->add_option("--dashboard-listen", *listen,
                  "host:port to serve the training dashboard on (a page and its JSON API, plain HTTP; beyond "
                  "loopback only with the token; port 0 picks a free one; default: none)");
}

inline absl::StatusOr<std::unique_ptr<rpc::Dashboard>> StartDashboard(const std::string& command,
                                                                      const rpc::DashboardOptions& options,
                                                                      std::optional<rpc::LiveRun> live) {
  return StartServing<rpc::Dashboard>(command, "dashboard", options.listen,
                                      options.security.token.empty() ? "" : "?token=...",
                                      [&] { return rpc::Dashboard::Start(options, std::move(live)); });
}

}  // namespace desac::cli
