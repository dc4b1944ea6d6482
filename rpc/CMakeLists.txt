# The gRPC edge of the service: conversions, status mapping, the servers and
# their clients (the remote sampler of the learner, the actor process).
# desac_rpc_actor is what an actor process needs, without the learner (so
# without LibTorch: desac-actor links it alone); it uses job/'s status field
# list from its header only.
desac_library(desac_rpc_actor
  SOURCES auth.cc convert.cc actor_calls.cc remote_actor.cc http_server.cc metrics.cc
  DEPS desac_proto desac_actor desac_replay gRPC::grpc++ absl::synchronization absl::flat_hash_set absl::status
       absl::statusor fmt::fmt spdlog::spdlog prometheus-cpp::core PkgConfig::HTTPLIB)
# The dashboard's page, compiled in as a raw string literal; editing the page reconfigures.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/dashboard_page.html DESAC_DASHBOARD_PAGE)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS dashboard_page.html)
configure_file(dashboard_page.cc.in ${CMAKE_CURRENT_BINARY_DIR}/dashboard_page.cc @ONLY)
# The replay server and the status clients, without LibTorch (desac-replay, desac-status).
desac_library(desac_rpc_replay
  SOURCES server_start.cc replay_service.cc insert_stream.cc clients.cc
  DEPS desac_rpc_actor desac_proto desac_job_options desac_replay gRPC::grpc++ gRPC::grpc++_reflection
       absl::synchronization absl::status absl::statusor fmt::fmt spdlog::spdlog prometheus-cpp::core)
desac_library(desac_rpc
  SOURCES learner_service.cc remote_sampler.cc dashboard.cc ${CMAKE_CURRENT_BINARY_DIR}/dashboard_page.cc
  DEPS desac_rpc_replay desac_rpc_actor desac_proto desac_job desac_actor desac_replay gRPC::grpc++ gRPC::grpc++_reflection
       absl::synchronization absl::flat_hash_set absl::status absl::statusor fmt::fmt spdlog::spdlog
       prometheus-cpp::core PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
