# What an actor does, without the transport: K envs and batched inference.
desac_library(desac_actor
  SOURCES actor_core.cc actor_loop.cc
  DEPS desac_env desac_model desac_replay desac_common absl::status absl::statusor fmt::fmt)
