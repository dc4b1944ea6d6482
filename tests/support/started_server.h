// Tests' way to hold a started server (ReplayServer, LearnerServer): built
// into a pointer by Server::BuildAndStart; the bound port, or its error.
#pragma once

#include <memory>
#include <utility>

#include "absl/status/statusor.h"

namespace desac::testing {

template <typename Server, typename... Args>
absl::StatusOr<int> StartInto(std::unique_ptr<Server>* server, Args&&... args) {
  auto built = Server::BuildAndStart(std::forward<Args>(args)...);
  if (!built.ok()) return built.status();
  *server = std::move(*built);
  return (*server)->port();
}

}  // namespace desac::testing
