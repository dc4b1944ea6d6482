# The gRPC edge of the service: conversions, status mapping and the servers.
desac_library(desac_rpc
  SOURCES convert.cc replay_service.cc
  DEPS desac_proto desac_replay gRPC::grpc++ gRPC::grpc++_reflection absl::status absl::statusor fmt::fmt)
