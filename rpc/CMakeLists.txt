# The gRPC edge of the service: conversions, status mapping, the servers and
# their clients (the remote sampler of the learner, the actor process).
desac_library(desac_rpc
  SOURCES auth.cc convert.cc server_start.cc replay_service.cc learner_service.cc remote_sampler.cc remote_actor.cc clients.cc
          metrics.cc
  DEPS desac_proto desac_job desac_actor desac_replay gRPC::grpc++ gRPC::grpc++_reflection absl::synchronization absl::flat_hash_set
       absl::status absl::statusor fmt::fmt spdlog::spdlog prometheus-cpp::core PkgConfig::HTTPLIB)
