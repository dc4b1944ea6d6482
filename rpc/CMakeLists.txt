# The gRPC edge of the service: conversions, status mapping, the servers and
# their clients (the remote sampler of the learner, the actor process).
# desac_rpc_actor is what an actor process needs, without the learner (so
# without LibTorch: desac-actor links it alone); it uses job/'s status field
# list from its header only.
desac_library(desac_rpc_actor
  SOURCES auth.cc convert.cc actor_calls.cc remote_actor.cc metrics.cc
  DEPS desac_proto desac_actor desac_replay gRPC::grpc++ absl::synchronization absl::flat_hash_set absl::status
       absl::statusor fmt::fmt spdlog::spdlog prometheus-cpp::core PkgConfig::HTTPLIB)
desac_library(desac_rpc
  SOURCES server_start.cc replay_service.cc learner_service.cc remote_sampler.cc clients.cc
  DEPS desac_rpc_actor desac_proto desac_job desac_actor desac_replay gRPC::grpc++ gRPC::grpc++_reflection
       absl::synchronization absl::flat_hash_set absl::status absl::statusor fmt::fmt spdlog::spdlog
       prometheus-cpp::core PkgConfig::HTTPLIB)
