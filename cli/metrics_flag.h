// --metrics-listen: the Prometheus endpoint of a command that runs part of
// the service (rpc/metrics.h); and how every HTTP endpoint of a command starts.
#pragma once

#include <iostream>
#include <memory>
#include <string>
#include <utility>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "fmt/format.h"
#include "rpc/metrics.h"
#include "spdlog/spdlog.h"

namespace desac::cli {

// Null when `listen` is empty; else start() and, once it serves, a line
// "desac COMMAND: WHAT on http://HOST:PORT/PATH".
template <typename Endpoint, typename Start>
absl::StatusOr<std::unique_ptr<Endpoint>> StartServing(const std::string& command, const char* what,
                                                       const std::string& listen, const std::string& path,
                                                       Start&& start) {
  if (listen.empty()) return std::unique_ptr<Endpoint>();
  absl::StatusOr<std::unique_ptr<Endpoint>> endpoint = std::forward<Start>(start)();
  if (endpoint.ok()) {
    spdlog::info("desac {}: {} on http://{}:{}/{}", command, what, listen.substr(0, listen.rfind(':')),
                 (*endpoint)->port(), path);
  }
  return endpoint;
}

inline void AddMetricsFlag(CLI::App* app, std::string* listen) {
  app->add_option("--metrics-listen", *listen,
                  "host:port to serve Prometheus metrics on (GET /metrics, plain HTTP, no token; port 0 picks a "
                  "free one; default: none)");
}

inline absl::StatusOr<std::unique_ptr<rpc::Metrics>> StartMetrics(const std::string& command,
                                                                  const std::string& listen) {
  return StartServing<rpc::Metrics>(command, "metrics", listen, "metrics", [&] { return rpc::Metrics::Start(listen); });
}

}  // namespace desac::cli
