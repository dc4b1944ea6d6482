// --dashboard-listen: the live dashboard of a command that trains
// (rpc/dashboard.h), beside its metrics endpoint.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "rpc/dashboard.h"
#include "spdlog/spdlog.h"

namespace desac::cli {

inline void AddDashboardFlag(CLI::App* app, std::string* listen) {
  app->add_option("--dashboard-listen", *listen,
                  "host:port to serve the training dashboard on (a page and its JSON API, plain HTTP; beyond "
                  "loopback only with the token; port 0 picks a free one; default: none)");
}

// Null when `listen` is empty; prints the address to open.
inline absl::StatusOr<std::unique_ptr<rpc::Dashboard>> StartDashboard(const std::string& command,
                                                                      rpc::DashboardOptions options,
                                                                      std::optional<rpc::LiveRun> live) {
  if (options.listen.empty()) return std::unique_ptr<rpc::Dashboard>();
  absl::StatusOr<std::unique_ptr<rpc::Dashboard>> dashboard = rpc::Dashboard::Start(options, std::move(live));
  if (dashboard.ok()) {
    spdlog::info("desac {}: dashboard on http://{}:{}/{}", command, options.listen.substr(0, options.listen.rfind(':')),
                 (*dashboard)->port(), options.security.token.empty() ? "" : "?token=...");
  }
  return dashboard;
}

}  // namespace desac::cli
