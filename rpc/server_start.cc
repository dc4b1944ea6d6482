#include "rpc/server_start.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "fmt/format.h"
#include "rpc/metrics.h"

namespace desac::rpc {

absl::StatusOr<StartedServer> StartServer(const std::string& name, const std::string& listen,
                                          const ServerSecurity& security, int max_message_bytes, int keepalive_ms,
                                          grpc::Service* service, ServerMetrics* metrics,
                                          void (*configure)(grpc::ServerBuilder&, int), int configure_arg) {
  if (auto s = CheckListenAllowed(name, listen, security); !s.ok()) return s;
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  StartedServer started;
  builder.AddListeningPort(listen, ServerCredentialsOf(security), &started.port);
  builder.SetMaxReceiveMessageSize(max_message_bytes);
  builder.SetMaxSendMessageSize(max_message_bytes);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, keepalive_ms);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, keepalive_ms);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  // Clients ping every kClientKeepaliveMs (rpc/auth.h); a server that counted
  // those as abuse (its default: one per 5 minutes without data) would drop them.
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, kClientKeepaliveMs / 2);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  // gRPC's default SO_REUSEPORT lets a second server bind a busy port and share its calls.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  if (configure != nullptr) configure(builder, configure_arg);
  if (metrics != nullptr) metrics->Instrument(builder);
  builder.RegisterService(service);
  started.server = builder.BuildAndStart();
  if (started.server == nullptr || started.port == 0) {
    return absl::UnavailableError(fmt::format("{} server: cannot listen on {}", name, listen));
  }
  return started;
}

}  // namespace desac::rpc
