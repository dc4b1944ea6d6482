// Tests' way to hold a started server (ReplayServer, LearnerServer): built
// into a pointer by Server::BuildAndStart; the bound port, or its error. And
// the replay most tests serve.
#pragma once

#include <memory>
#include <utility>

#include "absl/status/statusor.h"
#include "rpc/replay_service.h"
#include "tests/support/random_transitions.h"

namespace desac::testing {

template <typename Server, typename... Args>
absl::StatusOr<int> StartInto(std::unique_ptr<Server>* server, Args&&... args) {
  auto built = Server::BuildAndStart(std::forward<Args>(args)...);
  if (!built.ok()) return built.status();
  *server = std::move(*built);
  return (*server)->port();
}

// A replay of the test spec without a rate limiter: every chunk goes in at
// once, one row suffices to sample.
inline rpc::ReplayServerOptions UnlimitedReplay(int64_t capacity) {
  rpc::ReplayServerOptions o;
  o.buffer.spec = TestSpec();
  o.buffer.capacity = capacity;
  o.buffer.limiter.samples_per_insert = 0;
  o.buffer.limiter.min_size_to_sample = 1;
  return o;
}

}  // namespace desac::testing
