desac_library(desac_replay
  SOURCES transitions.cc rate_limiter.cc replay_buffer.cc snapshot_format.cc checkpoint.cc
  DEPS desac_common absl::status absl::statusor absl::synchronization absl::time fmt::fmt spdlog::spdlog ZLIB::ZLIB Threads::Threads)
