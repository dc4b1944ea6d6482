# What an actor does, without the transport: K envs and batched inference
# (the policy in Eigen: no torch).
desac_library(desac_actor
  SOURCES actor_core.cc actor_loop.cc
  DEPS desac_env desac_eigen_policy desac_model_options desac_replay desac_common absl::status absl::statusor
       fmt::fmt)
