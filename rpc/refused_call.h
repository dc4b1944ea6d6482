// A callback-API call refused before it started (a missing token, a bad
// argument): finished at once with the status, deleted when gRPC is done.
#pragma once

#include <grpcpp/support/server_callback.h>

namespace desac::rpc {

template <typename Reactor>
class RefusedCall final : public Reactor {
 public:
  explicit RefusedCall(const grpc::Status& status) { this->Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace desac::rpc
