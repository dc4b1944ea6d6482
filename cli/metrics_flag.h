// --metrics-listen: the Prometheus endpoint of a command that runs part of
// the service (rpc/metrics.h).
#pragma once

#include <iostream>
#include <memory>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "fmt/format.h"
#include "rpc/metrics.h"
#include "spdlog/spdlog.h"

namespace desac::cli {

inline void AddMetricsFlag(CLI::App* app, std::string* listen) {
  app->add_option("--metrics-listen", *listen,
                  "host:port to serve Prometheus metrics on (GET /metrics, plain HTTP, no token; port 0 picks a "
                  "free one; default: none)");
}

// Null when `listen` is empty; prints where it serves.
inline absl::StatusOr<std::unique_ptr<rpc::Metrics>> StartMetrics(const std::string& command,
                                                                  const std::string& listen) {
  if (listen.empty()) return std::unique_ptr<rpc::Metrics>();
  absl::StatusOr<std::unique_ptr<rpc::Metrics>> metrics = rpc::Metrics::Start(listen);
  if (metrics.ok()) {
    spdlog::info("desac {}: metrics on http://{}:{}/metrics", command, listen.substr(0, listen.rfind(':')),
                 (*metrics)->port());
  }
  return metrics;
}

}  // namespace desac::cli
