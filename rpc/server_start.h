// Starting a gRPC server the way every desac server starts: one listening
// address (port 0 picks a free one), a message size cap, the standard health
// service and server reflection.
#pragma once

#include <memory>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "rpc/auth.h"

namespace grpc {
class Server;
class ServerBuilder;
class Service;
}  // namespace grpc

namespace desac::rpc {

class ServerMetrics;

struct StartedServer {
  std::unique_ptr<grpc::Server> server;
  int port = 0;
};

// `name` says whose server failed in the error. `configure`, if given, adds
// channel arguments before the server starts. FailedPrecondition if
// `security` does not allow the address (CheckListenAllowed), Unavailable if
// it cannot bind.
// The server pings every connection after `keepalive_ms` without traffic and
// drops one whose peer does not answer within as long again, so a vanished
// client (a partition, a frozen process) does not hold a stream open.
// `metrics`, if given, times every call.
absl::StatusOr<StartedServer> StartServer(const std::string& name, const std::string& listen,
                                          const ServerSecurity& security, int max_message_bytes, int keepalive_ms,
                                          grpc::Service* service, ServerMetrics* metrics,
                                          void (*configure)(grpc::ServerBuilder&, int) = nullptr,
                                          int configure_arg = 0);

}  // namespace desac::rpc
